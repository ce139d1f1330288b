"""
The plant (eq. 4, 8) against MuJoCo, an independent rigid-body engine, as its ground truth.

MuJoCo's model: one body on a ball joint at the pivot (the world origin), the same mass, the
centre of mass at r_cm in the body frame with the centroidal inertia the package's plant
reads under ``inertia_about: centroid`` (the paper's J, a valid body: 5.3 + 9.5 >= 14.5),
gravity along -n3, no contact, damping or armature. The disturbance d_b is off in both
(MuJoCo holds an applied force over a step, the plant evaluates d_b(t) at RK4's stages).

Conventions, converted here once with scipy's Rotation:

* MuJoCo's ball-joint qpos is the unit quaternion (w, x, y, z) of the body in the world:
  its matrix R maps body components to world ones, so R = D' with D = D^{b/n}, and the
  package's MRP of D is scipy's ``as_mrp()`` of that rotation (core/attitude.py).
* MuJoCo's ball-joint qvel is the angular velocity in the body (child) frame, omega_b^{b/n},
  the plant's w; its qfrc_applied on the joint is a torque in body components, the plant's
  u_b held constant in the body frame. The test checks the first against cvel.
* The centre of mass in world components is MuJoCo's xipos, the plant's D' r_cm.
"""

import math

import mujoco
import numpy as np
from pendulum3d_ros.core.attitude import euler123_to_mrp, mrp_to_dcm
from pendulum3d_ros.core.perturbation import Perturbation, true_plant
from pendulum3d_ros.core.plant import Disturbance, Integrator, PlantParams, step
import pytest
from scipy.spatial.transform import Rotation

QUIET = Disturbance(amplitude=(0.0, 0.0, 0.0))
NOMINAL = PlantParams(disturbance=QUIET)                  # J read as centroidal below
PLANT = true_plant(NOMINAL, Perturbation(inertia_about='centroid'))
X0 = (euler123_to_mrp((0.6, -0.4, 0.3)), (0.8, -0.5, 1.2))   # tilted, spinning [rad/s]
TORQUE = (3.0, -2.0, 1.5)                                  # constant body torque [N m]
DURATION = 2.0


def mujoco_model(dt: float):
    j = NOMINAL.inertia
    xml = f"""<mujoco>
      <option timestep="{dt!r}" integrator="RK4" gravity="0 0 {-NOMINAL.gravity!r}"/>
      <worldbody>
        <body name="pendulum">
          <joint name="pivot" type="ball"/>
          <inertial pos="{' '.join(repr(c) for c in NOMINAL.r_cm)}" mass="{NOMINAL.mass!r}"
                    diaginertia="{j[0][0]!r} {j[1][1]!r} {j[2][2]!r}"/>
        </body>
      </worldbody>
    </mujoco>"""
    return mujoco.MjModel.from_xml_string(xml)


def centre_of_mass(p):
    d = mrp_to_dcm(p)
    return np.asarray(d).T @ np.asarray(NOMINAL.r_cm)            # D' r_cm


def run_mujoco(dt: float, torque, samples: int):
    """Return [(t, com_n, w_b)] at `samples` evenly spaced times of the run."""
    model = mujoco_model(dt)
    data = mujoco.MjData(model)
    data.qpos[:] = Rotation.from_mrp(X0[0]).as_quat(scalar_first=True)
    data.qvel[:] = X0[1]
    data.qfrc_applied[:] = torque
    steps = round(DURATION / dt)
    every = steps // samples
    out = []
    for k in range(1, steps + 1):
        mujoco.mj_step(model, data)
        if k % every == 0:
            mujoco.mj_forward(model, data)
            out.append((k * dt, data.xipos[1].copy(), data.qvel.copy()))
    return out


def run_plant(dt: float, torque, integrator: Integrator, samples: int):
    steps = round(DURATION / dt)
    every = steps // samples
    x, out = X0, []
    for k in range(steps):
        x = step(k * dt, x, torque, dt, PLANT, integrator)
        if (k + 1) % every == 0:
            out.append(((k + 1) * dt, centre_of_mass(x[0]), np.asarray(x[1])))
    return out


def worst(a, b) -> float:
    return max(max(np.abs(ca - cb).max(), np.abs(wa - wb).max())
               for (_, ca, wa), (_, cb, wb) in zip(a, b))


def test_mujocos_ball_joint_velocity_is_the_body_rate():
    model = mujoco_model(1e-4)
    data = mujoco.MjData(model)
    rotation = Rotation.from_mrp(X0[0])
    data.qpos[:] = rotation.as_quat(scalar_first=True)
    data.qvel[:] = X0[1]
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.cvel[1][:3], rotation.apply(X0[1]), atol=1e-12)
    np.testing.assert_allclose(data.xipos[1], centre_of_mass(X0[0]), atol=1e-15)


@pytest.mark.parametrize('torque', [(0.0, 0.0, 0.0), TORQUE], ids=['free', 'torque'])
def test_the_rk4_plant_follows_mujoco_to_1e_9_over_2_s(torque):
    truth = run_mujoco(1e-4, torque, 20)
    ours = run_plant(1e-4, torque, Integrator.RK4, 20)
    assert [t for t, _, _ in ours] == pytest.approx([t for t, _, _ in truth])
    # The motion is large: the centre of mass sweeps tens of centimetres, the rate changes.
    assert np.ptp([c for _, c, _ in truth], axis=0).max() > 0.1
    assert worst(ours, truth) < 1e-9


def test_the_euler_plants_error_against_mujoco_falls_like_dt():
    truth = run_mujoco(1e-4, TORQUE, 10)
    errors = [worst(run_plant(dt, TORQUE, Integrator.EULER, 10), truth)
              for dt in (2e-3, 1e-3, 5e-4)]
    rates = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(abs(rate - 1.0) < 0.2 for rate in rates), (errors, rates)
