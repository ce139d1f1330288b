"""
Departures from the paper's setting, each zero (or scale 1) by default: the robustness study.

The paper proves predefined-time convergence for a known pendulum, continuous exact sensing,
no delay and a matched disturbance below kappa. `Perturbation` names how a run departs from
that: the applied torque saturated, the plant's model off the controller's nominal one, noisy
sensing, a computation delay, a disturbance beyond the design. The offline simulator, the batch
engine and the plant node apply it through the same functions here, which take a vector as a
tuple of three components, floats or numpy arrays over a batch's rows alike, and use only
+, -, *, /, sqrt and comparisons (rounded alike everywhere): a batch row equals the scalar run.

- Saturation: u := u min(1, U / |u|) (or each |u_i| <= U), before the delay.
- Delay: the torque applied over [t_k, t_k + dt] answers the state at t_(k - d); zero before.
- Model error: the plant's m, J and r_cm are the nominal ones scaled, J also rotated by an
  angle about the axis (1, 1, 1) / sqrt(3) (R J R'); the controller keeps the nominal model.
  With ``inertia_about: centroid`` the plant reads that J as about its centre of mass, as the
  text after eq. (6) calls J_b, and turns about the pivot with J + m (|r|^2 I - r r')
  (parallel axes); the controller keeps the paper's J as about the pivot (eq. 8).
- Sensor noise: per step n_a, n_w ~ N(0, I_3); the attitude the controller sees is the true one
  followed by the rotation of MRP sigma_a n_a / 4 (angle 4 atan(sigma_a |n_a| / 4), about
  sigma_a |n_a| [rad]: rational, so no trigonometry enters), the rate w + sigma_w n_w [rad/s].
  Row i of a batch draws from the stream of seed noise_seed + i, the scalar run from noise_seed.
- Disturbance: d_b's amplitude and frequency scaled (kappa stays the design's).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, replace
import math
from typing import Optional, Sequence

from pendulum3d_ros.core import checks
from pendulum3d_ros.core.attitude import mrp_to_quat, quat_multiply
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.param_field import described
from pendulum3d_ros.core.plant import (Disturbance, InertiaAbout, parallel_axis, PlantParams,
                                       warn_if_not_a_body)
from pendulum3d_ros.core.vec3 import matmul, transpose

#: Steps of noise drawn at a time from each stream (the stream does not depend on it).
NOISE_BLOCK = 1000
#: The axis about which `inertia_rotation` turns the principal axes of J.
ROTATION_AXIS = (1.0 / math.sqrt(3.0),) * 3


@dataclass(frozen=True)
class Perturbation:
    """How the plant departs from the paper's setting; the defaults are the paper's setting."""

    saturation: float = described(0.0, 'actuator limit U [N m]: the applied torque is clipped '
                                  'to |u| <= U (0: none)', 0.0, 1e9)
    per_axis: bool = described(False, 'saturate each axis, |u_i| <= U, instead of the norm')
    mass_scale: float = described(1.0, "the plant's mass over the controller's nominal one",
                                  1e-3, 1e3)
    inertia_scale: float = described(1.0, "the plant's inertia over the nominal one",
                                     1e-3, 1e3)
    inertia_rotation: float = described(0.0, "the plant's principal axes turned by this about "
                                        '(1, 1, 1) [rad]', -math.pi, math.pi)
    r_cm_scale: float = described(1.0, "the plant's r_cm over the nominal one", 0.0, 1e3)
    attitude_noise: float = described(0.0, 'sigma of the measured attitude, a small rotation '
                                      '[rad]', 0.0, 1.0)
    rate_noise: float = described(0.0, 'sigma of the measured body rate [rad/s]', 0.0, 100.0)
    noise_seed: int = described(0, 'seed of the sensor noise', 0, 2 ** 31 - 1)
    delay_steps: int = described(0, 'steps between a state and the torque applied for it',
                                 0, 1000)
    disturbance_scale: float = described(1.0, "d_b's amplitude over the paper's (kappa is not "
                                         'changed)', 0.0, 1e6)
    disturbance_frequency_scale: float = described(1.0, "d_b's frequency over the paper's",
                                                   0.0, 1e6)
    inertia_about: str = described('pivot', "pivot | centroid: the point the plant's "
                                   'model.inertia is about; centroid turns the plant about '
                                   "the pivot with J + m (|r|^2 I - r r'), the controller "
                                   'keeps J')

    def __post_init__(self):
        for f in ('saturation', 'attitude_noise', 'rate_noise', 'disturbance_scale',
                  'disturbance_frequency_scale', 'r_cm_scale'):
            checks.non_negative(f'perturbation.{f}', getattr(self, f))
        for f in ('mass_scale', 'inertia_scale'):
            checks.positive(f'perturbation.{f}', getattr(self, f))
        checks.finite('perturbation.inertia_rotation', self.inertia_rotation)
        for f in ('delay_steps', 'noise_seed'):
            value = getattr(self, f)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ParameterError(f'perturbation.{f} must be an integer >= 0, got {value!r}')
        if self.inertia_about not in [k.value for k in InertiaAbout]:
            raise ParameterError(f'perturbation.inertia_about must be pivot or centroid, got '
                                 f'{self.inertia_about!r}')
        if not isinstance(self.per_axis, bool):
            raise ParameterError(f'perturbation.per_axis must be true or false, got '
                                 f'{self.per_axis!r}')

    @property
    def noisy(self) -> bool:
        return self.attitude_noise > 0.0 or self.rate_noise > 0.0

    @property
    def model_error(self) -> bool:
        return (self.mass_scale, self.inertia_scale, self.inertia_rotation, self.r_cm_scale,
                self.disturbance_scale, self.disturbance_frequency_scale,
                self.inertia_about) != (1, 1, 0, 1, 1, 1, InertiaAbout.PIVOT.value)


#: The fields `pendulum3d study robustness --perturb` sweeps (not the flag and the seed).
SWEEPABLE = ('saturation', 'mass_scale', 'inertia_scale', 'inertia_rotation', 'r_cm_scale',
             'attitude_noise', 'rate_noise', 'delay_steps', 'disturbance_scale',
             'disturbance_frequency_scale')


def with_value(perturbation: Perturbation, name: str, value: float) -> Perturbation:
    """Return `perturbation` with field `name` set to `value` (delay_steps: a whole number)."""
    if name not in SWEEPABLE:
        raise ParameterError(f'unknown perturbation {name!r}; known: {", ".join(SWEEPABLE)}')
    if name == 'delay_steps':
        if value != int(value):
            raise ParameterError(f'delay_steps must be whole numbers, got {value!r}')
        value = int(value)
    return replace(perturbation, **{name: value})


# --- model error and disturbance -------------------------------------------------------------

def rotation_matrix(angle: float):
    """Return R of the rotation by `angle` [rad] about ROTATION_AXIS (Rodrigues' formula)."""
    c, s = math.cos(angle), math.sin(angle)
    a = ROTATION_AXIS
    return tuple(tuple((c if i == j else 0.0) + (1.0 - c) * a[i] * a[j]
                       + s * (0.0 if i == j else (-1.0 if (j - i) % 3 == 1 else 1.0)
                              * a[3 - i - j])
                       for j in range(3)) for i in range(3))


def true_plant(nominal: PlantParams, perturbation: Perturbation) -> PlantParams:
    """
    Return the plant the torque acts on: `nominal` itself unless the model is off.

    Warns once (NotABodyWarning) when its inertia is no rigid body's (plant.body_violation).
    """
    actual = _perturbed(nominal, perturbation)
    warn_if_not_a_body(actual)
    return actual


def _perturbed(nominal: PlantParams, perturbation: Perturbation) -> PlantParams:
    if not perturbation.model_error:
        return nominal
    pt = perturbation
    j = tuple(tuple(pt.inertia_scale * v for v in row) for row in nominal.inertia)
    if pt.inertia_rotation:
        r = rotation_matrix(pt.inertia_rotation)
        j = matmul(matmul(r, j), transpose(r))
        j = tuple(tuple(0.5 * (j[i][k] + j[k][i]) for k in range(3)) for i in range(3))
    mass = pt.mass_scale * nominal.mass
    r_cm = tuple(pt.r_cm_scale * r for r in nominal.r_cm)
    if pt.inertia_about == InertiaAbout.CENTROID.value:
        j = parallel_axis(j, mass, r_cm)
    d = nominal.disturbance
    disturbance = Disturbance(amplitude=tuple(pt.disturbance_scale * a for a in d.amplitude),
                              frequency=pt.disturbance_frequency_scale * d.frequency,
                              phase=d.phase)
    return replace(nominal, mass=mass, inertia=j, r_cm=r_cm, disturbance=disturbance)


# --- the actuator: saturation, then delay ----------------------------------------------------

def saturate(u, limit: float, per_axis: bool = False):
    """Return u clipped to |u| <= limit (per axis: |u_i| <= limit); floats or arrays."""
    import numpy as np          # here: loading a scenario (core.config) must not load numpy
    if all(type(c) is float for c in u):
        return tuple(float(c) for c in saturate(tuple(np.float64(c) for c in u), limit,
                                                per_axis))
    if per_axis:
        return tuple(np.minimum(np.maximum(c, -limit), limit) for c in u)
    n = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    over = n > limit
    f = np.where(over, limit / np.where(over, n, 1.0), 1.0)
    v = tuple(f * c for c in u)
    # limit / |u| rounds up one time in a few: step f down until |f u| <= limit holds exactly.
    for _ in range(4):
        high = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) > limit
        if not np.any(high):
            break
        f = np.where(high, np.nextafter(f, 0.0), f)
        v = tuple(f * c for c in u)
    return v


class Actuator:
    """What turns the law's torque into the applied one: saturation, then `delay_steps`."""

    def __init__(self, perturbation: Perturbation, zero):
        self.perturbation = perturbation
        self.queue = deque([zero] * perturbation.delay_steps)

    def apply(self, u):
        """Return the torque to hold over this step, given the law's answer to this state."""
        pt = self.perturbation
        if pt.saturation > 0.0:
            u = saturate(u, pt.saturation, pt.per_axis)
        if self.queue:
            self.queue.append(u)
            u = self.queue.popleft()
        return u


# --- the sensor: noise streams ---------------------------------------------------------------

class Sensor:
    """Per-row noise streams: n_a, n_w ~ N(0, I_3) per step, seeded per row."""

    def __init__(self, perturbation: Perturbation, seeds: Sequence[int]):
        import numpy as np
        self.perturbation = perturbation
        self.streams = [np.random.default_rng(int(s)) for s in seeds]
        self.block = None           # (NOISE_BLOCK, 6, rows) draws
        self.first = -NOISE_BLOCK

    def draws(self, k: int):
        """Return the (6, rows) normal draws of step k (steps are taken in order)."""
        if k >= self.first + NOISE_BLOCK:
            import numpy as np
            self.first = k
            self.block = np.ascontiguousarray(np.stack(
                [s.standard_normal((NOISE_BLOCK, 6)) for s in self.streams], axis=2))
        return self.block[k - self.first]

    def measure(self, k: int, p, w, scalar: bool = False):
        """
        Return (q, w_m): the quaternion of the attitude the controller sees, the rate it sees.

        `p`, `w` are the true MRP and rate (components); `scalar`: floats out, for one row.
        """
        n = self.draws(k)
        if scalar:
            n = [float(v) for v in n[:, 0]]
        pt = self.perturbation
        q = mrp_to_quat(p)
        if pt.attitude_noise > 0.0:
            c = 0.25 * pt.attitude_noise
            q = quat_multiply(mrp_to_quat((c * n[0], c * n[1], c * n[2])), q)   # noise after D
        if pt.rate_noise > 0.0:
            w = (w[0] + pt.rate_noise * n[3], w[1] + pt.rate_noise * n[4],
                 w[2] + pt.rate_noise * n[5])
        return q, w


def sensor_for(perturbation: Perturbation, rows: int = 1,
               first_seed: Optional[int] = None) -> Optional[Sensor]:
    """Return the sensor of `rows` rows (seeds first_seed + i, default noise_seed), or None."""
    if not perturbation.noisy:
        return None
    first = perturbation.noise_seed if first_seed is None else int(first_seed)
    return Sensor(perturbation, range(first, first + rows))
