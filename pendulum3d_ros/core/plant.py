"""
The 3D pendulum (eq. 4, 8): parameters, gravity torque, disturbance, integrators.

State x = (p, w): p is the MRP of D^{b/n} (body w.r.t. inertial), w = omega_b^{b/n} the body
angular velocity in body components [rad/s]. The inertial axis n3 points up: gravity acts
along -n3, so with the centre of mass on +b3 the attitude p = 0 is the upright (inverted)
equilibrium and p with |p| = 1 about a horizontal axis hangs down.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math
from typing import Callable, Optional, Tuple
import warnings

from pendulum3d_ros.core import checks
from pendulum3d_ros.core.attitude import mrp_rate, short_mrp, up_in_body
from pendulum3d_ros.core.exceptions import NotABodyWarning, ParameterError
from pendulum3d_ros.core.param_field import described
from pendulum3d_ros.core.vec3 import (add, cross, FloatMath, inverse, Mat, mat, matvec, scale, sub,
                                      Vec)

State = Tuple[Vec, Vec]


class InertiaAbout(enum.Enum):
    """The point the plant takes `PlantParams.inertia` about: the pivot B or the centre of mass."""

    PIVOT = 'pivot'          # as eq. (8) uses J_b: h_b = J_b w about B
    CENTROID = 'centroid'    # as the text after eq. (6) calls J_b: centroidal


class Integrator(enum.Enum):
    """Fixed-step integrators; the torque is held constant over each step (zero-order hold)."""

    EULER = 'euler'
    RK4 = 'rk4'


@dataclass(frozen=True)
class Disturbance:
    """d_b per body axis: amplitude [N m] * sin(2 pi frequency [Hz] t + phase [rad])."""

    # The paper's d_b (section 4), which kappa = |d| + 0.05 of the three laws is sized for.
    amplitude: Vec = described((0.1, 0.1, 0.1), 'd_b amplitude per axis [N m]', read_only=True)
    frequency: float = described(0.5, 'd_b frequency [Hz]', 0.0, 1e3, True)
    phase: Vec = described((0.0, 0.0, 0.0), 'd_b phase per axis [rad]', read_only=True)

    def __post_init__(self):
        object.__setattr__(self, 'amplitude',
                           checks.finite_vector('disturbance.amplitude', self.amplitude))
        object.__setattr__(self, 'frequency',
                           checks.non_negative('disturbance.frequency', self.frequency))
        object.__setattr__(self, 'phase', checks.finite_vector('disturbance.phase', self.phase))

    def at(self, t: float) -> Vec:
        """Return d_b(t) [N m]."""
        omega = 2.0 * math.pi * self.frequency
        a, ph = self.amplitude, self.phase
        return (a[0] * math.sin(omega * t + ph[0]), a[1] * math.sin(omega * t + ph[1]),
                a[2] * math.sin(omega * t + ph[2]))

    def bound(self) -> float:
        """Return rho >= sup |d_b(t)| (Assumption 1): the norm of the amplitude vector."""
        return math.sqrt(sum(a * a for a in self.amplitude))


@dataclass(frozen=True)
class PlantParams:
    """Physical constants of the 3D pendulum (section 4 of the paper)."""

    mass: float = described(30.5, 'pendulum mass m [kg]', 1e-6, 1e6, True)
    inertia: Mat = described(((5.3, 0.0, 0.0), (0.0, 9.5, 0.0), (0.0, 0.0, 14.5)),
                             'inertia J_b [kg m^2], row-major 3x3: about the pivot, '
                             "the plant's about the centre of mass under "
                             'perturbation.inertia_about centroid',
                             read_only=True)
    r_cm: Vec = described((0.0, 0.0, 0.22), 'centre of mass in the body frame [m]',
                          read_only=True)
    gravity: float = described(9.81, 'gravity g [m/s^2]', 0.0, 100.0, True)
    disturbance: Disturbance = Disturbance()

    def __post_init__(self):
        object.__setattr__(self, 'mass', checks.positive('mass', self.mass))
        object.__setattr__(self, 'gravity', checks.non_negative('gravity', self.gravity))
        object.__setattr__(self, 'r_cm', checks.finite_vector('r_cm', self.r_cm))
        object.__setattr__(self, 'inertia', check_inertia(self.inertia))
        object.__setattr__(self, 'inertia_inverse', inverse(self.inertia))
        object.__setattr__(self, 'diagonal', _diagonal(self.inertia, self.inertia_inverse))

    @property
    def inertia_inv(self) -> Mat:
        """B = J^-1 (eq. 16)."""
        return self.inertia_inverse  # type: ignore[attr-defined]

    def inertia_times(self, w: Vec) -> Vec:
        """Return J w (without the products by zeros of a diagonal J: the same numbers)."""
        if self.diagonal is None:  # type: ignore[attr-defined]
            return matvec(self.inertia, w)
        j = self.diagonal[0]  # type: ignore[attr-defined]
        return (j[0] * w[0], j[1] * w[1], j[2] * w[2])

    def inertia_inv_times(self, v: Vec) -> Vec:
        """Return J^-1 v, as inertia_times."""
        if self.diagonal is None:  # type: ignore[attr-defined]
            return matvec(self.inertia_inverse, v)  # type: ignore[attr-defined]
        j = self.diagonal[1]  # type: ignore[attr-defined]
        return (j[0] * v[0], j[1] * v[1], j[2] * v[2])


def _diagonal(j: Mat, j_inv: Mat) -> Optional[Tuple[Vec, Vec]]:
    """Return the diagonals of J and J^-1 if every other entry of both is zero, else None."""
    if all(m[i][k] == 0.0 for m in (j, j_inv) for i in range(3) for k in range(3) if i != k):
        return (j[0][0], j[1][1], j[2][2]), (j_inv[0][0], j_inv[1][1], j_inv[2][2])
    return None


def check_inertia(value) -> Mat:
    """Return `value` as a symmetric positive definite 3x3 matrix or raise ParameterError."""
    try:
        rows = [list(r) for r in value]
    except TypeError:
        raise ParameterError(f'inertia must be a 3x3 matrix, got {value!r}') from None
    if len(rows) != 3 or any(len(r) != 3 for r in rows):
        raise ParameterError(f'inertia must be a 3x3 matrix, got {value!r}')
    j = mat([[checks.finite(f'inertia[{i}][{k}]', v) for k, v in enumerate(r)]
             for i, r in enumerate(rows)])
    asymmetry = max(abs(j[i][k] - j[k][i]) for i in range(3) for k in range(3))
    if asymmetry > 1e-12 * max(abs(v) for r in j for v in r):
        raise ParameterError(f'inertia must be symmetric, got {value!r}')
    # Sylvester's criterion: all leading principal minors > 0.
    m1 = j[0][0]
    m2 = j[0][0] * j[1][1] - j[0][1] * j[1][0]
    m3 = (j[0][0] * (j[1][1] * j[2][2] - j[1][2] * j[2][1])
          - j[0][1] * (j[1][0] * j[2][2] - j[1][2] * j[2][0])
          + j[0][2] * (j[1][0] * j[2][1] - j[1][1] * j[2][0]))
    if min(m1, m2, m3) <= 0.0:
        raise ParameterError(f'inertia must be positive definite (leading minors {m1:g}, '
                             f'{m2:g}, {m3:g} must all be > 0), got {value!r}')
    return j


def parallel_axis(j: Mat, mass: float, r: Vec) -> Mat:
    """Return J + m (|r|^2 I - r r'): the inertia J about the centre of mass moved by r."""
    rr = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    return tuple(tuple(j[i][k] + mass * ((rr if i == k else 0.0) - r[i] * r[k])
                       for k in range(3)) for i in range(3))


def centroidal_inertia(params: PlantParams) -> Mat:
    """Return the inertia about the centre of mass, J_b - m (|r|^2 I - r r') (parallel axes)."""
    return parallel_axis(params.inertia, -params.mass, params.r_cm)


def principal_moments(j: Mat) -> Vec:
    """Return the eigenvalues of the symmetric 3x3 `j`, ascending (the trigonometric form)."""
    q = (j[0][0] + j[1][1] + j[2][2]) / 3.0
    off = j[0][1] ** 2 + j[0][2] ** 2 + j[1][2] ** 2
    scale_sq = (sum((j[i][i] - q) ** 2 for i in range(3)) + 2.0 * off) / 6.0
    if scale_sq <= 0.0:
        return q, q, q
    s = math.sqrt(scale_sq)
    b = tuple(tuple((j[i][k] - (q if i == k else 0.0)) / s for k in range(3)) for i in range(3))
    det = (b[0][0] * (b[1][1] * b[2][2] - b[1][2] * b[2][1])
           - b[0][1] * (b[1][0] * b[2][2] - b[1][2] * b[2][0])
           + b[0][2] * (b[1][0] * b[2][1] - b[1][1] * b[2][0]))
    phi = math.acos(max(-1.0, min(1.0, det / 2.0))) / 3.0
    high = q + 2.0 * s * math.cos(phi)
    low = q + 2.0 * s * math.cos(phi + 2.0 * math.pi / 3.0)
    return low, 3.0 * q - high - low, high


def body_violation(params: PlantParams) -> Optional[str]:
    """Return why the inertia about the centre of mass is no rigid body's, or None."""
    a, b, c = principal_moments(centroidal_inertia(params))
    # A body's principal moments about its centre of mass obey A + B >= C (the second
    # moments (A + B - C) / 2 = integral of z^2 dm are >= 0); rounding gets a little slack.
    if a + b >= c * (1.0 - 1e-12) and a > 0.0:
        return None
    return (f'the principal moments about the centre of mass, {a:.4g}, {b:.4g}, {c:.4g} '
            'kg m^2, break the triangle inequality A + B >= C: no rigid body has this inertia')


_SAID = set()


def warn_if_not_a_body(params: PlantParams) -> None:
    """Warn (NotABodyWarning, once per inertia, mass and r_cm) when the plant is no body."""
    key = (params.inertia, params.mass, params.r_cm)
    if key in _SAID:
        return
    _SAID.add(key)
    why = body_violation(params)
    if why is not None:
        warnings.warn(f'plant inertia {plain_matrix(params.inertia)} about the pivot: {why} '
                      '(the run goes on)', NotABodyWarning, stacklevel=3)


def plain_matrix(j: Mat) -> str:
    """Return J as 'diag(a, b, c)' when diagonal, else its rows."""
    if all(j[i][k] == 0.0 for i in range(3) for k in range(3) if i != k):
        return f'diag({j[0][0]:.4g}, {j[1][1]:.4g}, {j[2][2]:.4g})'
    return str(tuple(tuple(round(v, 6) for v in row) for row in j))


def gravity_torque(p: Vec, params: PlantParams) -> Vec:
    """Return l_b = -m g r_cm x D(p) e3 [N m] (eq. 8), r_cm in body components."""
    return scale(-params.mass * params.gravity, cross(params.r_cm, up_in_body(p)))


def angular_acceleration(p: Vec, w: Vec, torque: Vec, params: PlantParams) -> Vec:
    """Return dw/dt = J^-1 (-w x J w + l_b + torque) (eq. 8); `torque` is u_b + d_b."""
    total = add(sub(gravity_torque(p, params), cross(w, params.inertia_times(w))), torque)
    return params.inertia_inv_times(total)


def dynamics(t: float, x: State, u: Vec, params: PlantParams) -> State:
    """Return dx/dt = (1/4 Sigma(p) w, dw/dt) (eq. 4, 8) with control u_b and d_b(t)."""
    p, w = x
    return mrp_rate(p, w), angular_acceleration(p, w, add(u, params.disturbance.at(t)), params)


def _euler(f: Callable, t: float, x: State, dt: float) -> State:
    dp, dw = f(t, x)
    return add(x[0], scale(dt, dp)), add(x[1], scale(dt, dw))


def _rk4(f: Callable, t: float, x: State, dt: float) -> State:
    def shifted(k, h):
        return add(x[0], scale(h, k[0])), add(x[1], scale(h, k[1]))

    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, shifted(k1, 0.5 * dt))
    k3 = f(t + 0.5 * dt, shifted(k2, 0.5 * dt))
    k4 = f(t + dt, shifted(k3, dt))
    c = dt / 6.0
    return (add(x[0], scale(c, add(add(k1[0], scale(2.0, add(k2[0], k3[0]))), k4[0]))),
            add(x[1], scale(c, add(add(k1[1], scale(2.0, add(k2[1], k3[1]))), k4[1]))))


STEPPERS = {Integrator.EULER: _euler, Integrator.RK4: _rk4}


def step(t: float, x: State, u: Vec, dt: float, params: PlantParams,
         integrator: Integrator = Integrator.EULER, f: Callable = dynamics, xp=FloatMath) -> State:
    """
    Advance x from t to t + dt with u held constant; return the short-MRP state.

    After the step the MRP is switched to its shadow set when |p| > 1, so it stays bounded.
    `f(t, x, u, params)` defaults to the pendulum; tests pass other vector fields.
    """
    p, w = STEPPERS[integrator](lambda s, y: f(s, y, u, params), t, x, dt)
    return short_mrp(p, xp), w
