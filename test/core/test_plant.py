"""The plant against conservation laws and the integrators' convergence order."""

import math

import numpy as np
from pendulum3d_ros.core.attitude import euler123_to_mrp, mrp_to_dcm
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.plant import Disturbance, dynamics, gravity_torque, Integrator
from pendulum3d_ros.core.plant import PlantParams, step
import pytest

QUIET = Disturbance(amplitude=(0.0, 0.0, 0.0))
FREE = PlantParams(gravity=0.0, disturbance=QUIET)
HEAVY = PlantParams(disturbance=QUIET)
X0 = (euler123_to_mrp((0.3, -0.2, 0.5)), (0.4, -0.7, 1.1))
ZERO = (0.0, 0.0, 0.0)


def kinetic_energy(w, params):
    """Return 1/2 w' J w [J]."""
    return 0.5 * float(np.dot(w, np.array(params.inertia) @ w))


def potential_energy(p, params):
    """Return m g (r_cm in inertial components) . n3 [J]; n3 points up."""
    height = (np.array(mrp_to_dcm(p)).T @ params.r_cm)[2]       # (D' r_cm) . e3
    return params.mass * params.gravity * height


def inertial_momentum(x, params):
    """Return h_n = D' J w, the angular momentum about the pivot in inertial components."""
    return np.array(mrp_to_dcm(x[0])).T @ (np.array(params.inertia) @ x[1])


def run(params, x, dt, duration, integrator):
    for k in range(int(round(duration / dt))):
        x = step(k * dt, x, ZERO, dt, params, integrator)
    return x


def test_torque_free_conserves_momentum_and_energy():
    x = run(FREE, X0, 1e-3, 10.0, Integrator.RK4)
    np.testing.assert_allclose(inertial_momentum(x, FREE), inertial_momentum(X0, FREE),
                               rtol=1e-10)
    assert kinetic_energy(x[1], FREE) == pytest.approx(kinetic_energy(X0[1], FREE), rel=1e-10)


def test_shadow_switch_keeps_mrp_short_and_motion_smooth():
    """A free tumble passes |p| = 1 many times; momentum stays conserved across the switches."""
    fast = (X0[0], (3.0, -2.0, 4.0))
    x, norms = fast, []
    for k in range(5000):
        x = step(k * 1e-3, x, ZERO, 1e-3, FREE, Integrator.RK4)
        norms.append(np.linalg.norm(x[0]))
    assert max(norms) <= 1.0 and min(norms) < 0.5 and max(norms) > 0.99
    np.testing.assert_allclose(inertial_momentum(x, FREE), inertial_momentum(fast, FREE),
                               rtol=1e-9)


def reference_solution(params, duration):
    return run(params, X0, 1e-4, duration, Integrator.RK4)


@pytest.mark.parametrize('integrator, order', [(Integrator.RK4, 4), (Integrator.EULER, 1)])
def test_convergence_order(integrator, order):
    """Global error falls like dt^order (RK4: dt^4; explicit Euler: dt)."""
    truth = reference_solution(HEAVY, 1.0)
    errors = []
    steps = (0.02, 0.01, 0.005) if integrator is Integrator.RK4 else (0.004, 0.002, 0.001)
    for dt in steps:
        x = run(HEAVY, X0, dt, 1.0, integrator)
        errors.append(np.linalg.norm(np.subtract(x[1], truth[1])))
    rates = [math.log2(errors[i] / errors[i + 1]) for i in range(len(errors) - 1)]
    assert all(abs(rate - order) < 0.25 for rate in rates), rates


def test_gravity_only_conserves_energy():
    x = run(HEAVY, X0, 1e-3, 5.0, Integrator.RK4)
    e0 = kinetic_energy(X0[1], HEAVY) + potential_energy(X0[0], HEAVY)
    e1 = kinetic_energy(x[1], HEAVY) + potential_energy(x[0], HEAVY)
    assert abs(e1 - e0) < 1e-8 * (abs(e0) + HEAVY.mass * HEAVY.gravity * 0.22)


def test_gravity_torque_is_minus_gradient_of_potential():
    """l_b does the work that the potential loses: dU/dt = -l_b . w for any w."""
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(10):
        p = euler123_to_mrp(tuple(rng.uniform(-2, 2, 3)))
        w = tuple(rng.normal(size=3))
        p_dot = dynamics(0.0, (p, w), ZERO, HEAVY)[0]
        u_plus = potential_energy(tuple(np.add(p, h * np.array(p_dot))), HEAVY)
        u_minus = potential_energy(tuple(np.subtract(p, h * np.array(p_dot))), HEAVY)
        assert (u_plus - u_minus) / (2 * h) == pytest.approx(
            -np.dot(gravity_torque(p, HEAVY), w), abs=1e-6)


def test_gravity_torque_zero_upright_and_hanging():
    np.testing.assert_allclose(gravity_torque(ZERO, HEAVY), ZERO, atol=1e-15)
    hanging = euler123_to_mrp((math.pi, 0.0, 0.0))
    np.testing.assert_allclose(gravity_torque(hanging, HEAVY), ZERO, atol=1e-12)
    tilted = euler123_to_mrp((0.1, 0.0, 0.0))
    # Tilted about b1 the centre of mass falls further: torque about +/-b1, m g r sin(0.1).
    assert abs(gravity_torque(tilted, HEAVY)[0]) == pytest.approx(
        30.5 * 9.81 * 0.22 * math.sin(0.1), rel=1e-12)


def test_disturbance_matches_paper():
    d = PlantParams().disturbance
    assert d.at(0.5) == pytest.approx((0.1, 0.1, 0.1))      # sin(2 pi 0.5 0.5) = 1
    assert d.bound() == pytest.approx(math.sqrt(3) * 0.1)


@pytest.mark.parametrize('kwargs, match', [
    ({'inertia': ((1, 0, 0), (0, -1, 0), (0, 0, 1))}, 'inertia must be positive definite'),
    ({'inertia': ((1, 2, 0), (0, 1, 0), (0, 0, 1))}, 'inertia must be symmetric'),
    ({'inertia': ((1, 0), (0, 1))}, 'inertia must be a 3x3'),
    ({'mass': 0.0}, 'mass must be > 0'),
    ({'mass': float('nan')}, 'mass must be finite'),
    ({'r_cm': (0.0, float('inf'), 0.0)}, r'r_cm\[1\] must be finite'),
    ({'gravity': -1.0}, 'gravity must be >= 0'),
])
def test_bad_plant_values_refused(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        PlantParams(**kwargs)


def test_bad_disturbance_refused():
    with pytest.raises(ParameterError, match='disturbance.frequency must be >= 0'):
        Disturbance(frequency=-0.5)
