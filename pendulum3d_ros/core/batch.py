"""
Batch (vectorized) closed-loop simulator: N trajectories of one scenario at once.

The scalar core (`simulation.simulate`) is the reference. This module runs the same loop on
numpy arrays over the batch axis and, wherever it can, calls the *same* functions: a batch
vector is a tuple of three arrays of shape (N,) (the layout of `vec3`, one array per
component), so `vec3`, `attitude.mrp_to_dcm`, `attitude.sigma`, `plant.dynamics`, the
Euler/RK4 steppers of `plant` and `error_dynamics.df1_dx1` evaluate unchanged, in the same
order of operations, on whole batches. The three laws of `controllers` and the metrics of
`summary.RunSummary` are the very objects the scalar core uses, given `ArrayMath` (numpy's
sqrt, exp, pow and where) instead of `vec3.FloatMath`. Only what branches per value is
written again here: eq. (10) with its quaternion fallback, the shadow-set switch, the lift,
the quaternion round trip; and exact fast forms of the products with zeros (below).

The results equal the scalar core's bit for bit where numpy's exp and power round as the C
library's, and not always elsewhere: with AVX-512 numpy dispatches its own, one ulp off in
about one result in twenty, and the laws that are not Lipschitz (GFNTSMC's |xi'|^(1/2), the
exact GPTSMC's |x1|^-p1 once converged) amplify that bit. `test/core/test_batch.py` checks every
series of full runs of all three laws and both integrators against the scalar core, to 1e-10
of its scale while the law is Lipschitz and within bounds measured for the other regimes, and
the metrics; its docstring states the claim.

Arrays of shape (N, 3) go in and come out; inside, the (3, N) component layout keeps every
operation on contiguous rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import math
import time
from typing import Callable, Dict, Optional, Tuple

import numpy as np
from pendulum3d_ros.core.attitude import (EQ10_MIN_ZETA_SQUARED, mrp_rate, mrp_to_dcm, mrp_to_quat,
                                          via_quaternion)
from pendulum3d_ros.core.config import Scenario
from pendulum3d_ros.core.error_dynamics import Command, ErrorState
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.perturbation import Actuator, sensor_for, true_plant
from pendulum3d_ros.core.plant import STEPPERS
from pendulum3d_ros.core.simulation import dt_nanoseconds, step_count
from pendulum3d_ros.core.summary import RunSummary, SETTLE_TOL
from pendulum3d_ros.core.vec3 import add, cross, dot, matmul, matvec, scale, sub, transpose

BVec = Tuple[np.ndarray, np.ndarray, np.ndarray]


def to_components(a: np.ndarray) -> BVec:
    """Return the (N, 3) array `a` as three contiguous (N,) component arrays."""
    a = np.asarray(a, dtype=float)
    return (np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]),
            np.ascontiguousarray(a[:, 2]))


def from_components(v: BVec) -> np.ndarray:
    """Return three (N,) component arrays as one (N, 3) array."""
    return np.stack(np.broadcast_arrays(*v), axis=1).astype(float)


def norm(a: BVec) -> np.ndarray:
    """Return |a| per trajectory (vec3.norm's order of operations)."""
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


# --- attitude --------------------------------------------------------------------------------

def batch_dcm_to_mrp(d) -> BVec:
    """
    Return the short MRP of each attitude matrix (eq. 10), as `attitude.dcm_to_mrp` does.

    Rows whose trace(D) + 1 falls below the threshold of eq. (10) (error near 180 degrees)
    take the quaternion route, Shepperd's method, as there.
    """
    zeta_squared = d[0][0] + d[1][1] + d[2][2] + 1.0
    zeta = np.sqrt(np.maximum(zeta_squared, 0.0))
    k = 1.0 / (zeta * (zeta + 2.0))
    p = [k * (d[1][2] - d[2][1]), k * (d[2][0] - d[0][2]), k * (d[0][1] - d[1][0])]
    low = np.nonzero(~(zeta_squared > EQ10_MIN_ZETA_SQUARED))[0]
    if len(low):
        sub_d = tuple(tuple(np.broadcast_to(d[r][c], zeta.shape)[low] for c in range(3))
                      for r in range(3))
        q = batch_quat_to_mrp(batch_dcm_to_quat(sub_d))
        for c in range(3):
            p[c][low] = q[c]
    return p[0], p[1], p[2]


def batch_dcm_to_quat(d):
    """Return (w, x, y, z), w >= 0, of each matrix by Shepperd's method (attitude.dcm_to_quat)."""
    tr = d[0][0] + d[1][1] + d[2][2]
    i = np.argmax(np.stack([tr, d[0][0], d[1][1], d[2][2]]), axis=0)   # first largest
    a12, a21 = d[1][2] - d[2][1], d[2][0] - d[0][2]
    a01 = d[0][1] - d[1][0]
    s01, s02, s12 = d[0][1] + d[1][0], d[0][2] + d[2][0], d[1][2] + d[2][1]
    with np.errstate(invalid='ignore', divide='ignore'):
        r0 = np.sqrt(1.0 + tr)
        f0 = 0.5 / r0
        r1 = np.sqrt(1.0 + 2.0 * d[0][0] - tr)
        f1 = 0.5 / r1
        r2 = np.sqrt(1.0 + 2.0 * d[1][1] - tr)
        f2 = 0.5 / r2
        r3 = np.sqrt(1.0 + 2.0 * d[2][2] - tr)
        f3 = 0.5 / r3
        cases = ((0.5 * r0, f0 * a12, f0 * a21, f0 * a01),
                 (f1 * a12, 0.5 * r1, f1 * s01, f1 * s02),
                 (f2 * a21, f2 * s01, 0.5 * r2, f2 * s12),
                 (f3 * a01, f3 * s02, f3 * s12, 0.5 * r3))
    q = [np.choose(i, [cases[c][m] for c in range(4)]) for m in range(4)]
    negative = q[0] < 0.0
    return tuple(np.where(negative, -v, v) for v in q)


def batch_quat_to_mrp(q) -> BVec:
    """Return the short MRP of each quaternion (w, x, y, z) of any sign (attitude.quat_to_mrp)."""
    w, x, y, z = q
    n = np.sqrt(w * w + x * x + y * y + z * z)
    n = np.where(w < 0.0, -n, n)
    k = 1.0 / (n + w)
    return k * x, k * y, k * z


def batch_via_quaternion(p: BVec) -> BVec:
    """Return p after MRP -> quaternion -> MRP (attitude.via_quaternion), per trajectory."""
    return batch_quat_to_mrp(mrp_to_quat(p))


def batch_short_mrp(p: BVec) -> BVec:
    """Return p or its shadow -p / |p|^2, whichever has |p| <= 1 (attitude.short_mrp)."""
    pp = dot(p, p)
    far = pp > 1.0
    if not far.any():
        return p
    f = np.where(far, -1.0 / np.where(far, pp, 1.0), 1.0)
    return f * p[0], f * p[1], f * p[2]


def batch_lift_mrp(q: BVec, previous: Optional[BVec],
                   limit: Optional[float]) -> Tuple[BVec, np.ndarray, np.ndarray]:
    """
    Return (x1, crossed, reanchor) per trajectory, as `error_dynamics.lift_mrp` does.

    `q` is the short MRP of eq. (10), `previous` the last x1 (None at the first step).
    """
    no = np.zeros(q[0].shape[0], dtype=bool)
    if previous is None:
        return q, no, no
    qq = dot(q, q)
    nonzero = qq > 0.0
    f = -1.0 / np.where(nonzero, qq, 1.0)
    shadow = (f * q[0], f * q[1], f * q[2])
    d_short, d_shadow = sub(q, previous), sub(shadow, previous)
    closer = (dot(d_shadow, d_shadow) < dot(d_short, d_short)) & nonzero
    if limit is None:
        return q, closer, no
    too_far = closer & (-f > limit * limit)
    take = closer & ~too_far
    x1 = tuple(np.where(take, shadow[c], q[c]) for c in range(3))
    return x1, (dot(x1, x1) > 1.0) != (dot(previous, previous) > 1.0), too_far


# --- exact fast forms ------------------------------------------------------------------------
# The scalar functions evaluated on arrays spend most of their time multiplying by the zeros
# of skew matrices, of the identity and of a diagonal inertia. The forms below drop exactly
# those terms and keep every other operation in the scalar function's order, so the results
# are the same to the last bit (x + 0 = x, 0 x + y = y, (-a) b = -(a b) in IEEE arithmetic,
# up to the sign of a zero); test/core/test_batch.py compares them with the generic evaluation.

def _dcm_factors(p: BVec):
    """Return (8 k, -4 (1 - p'p) k), k = 1 / (1 + p'p)^2: the factors of eq. (10)'s DCM."""
    p0, p1, p2 = p
    pp = p0 * p0 + p1 * p1 + p2 * p2
    q = 1.0 + pp
    k = 1.0 / (q * q)
    return 8.0 * k, -4.0 * (1.0 - pp) * k


def fast_mrp_to_dcm(p: BVec):
    """Return attitude.mrp_to_dcm(p) on a batch: I + (8 [p x]^2 - 4 (1 - p'p) [p x]) k."""
    p0, p1, p2 = p
    k8, c = _dcm_factors(p)
    s00, s11, s22 = p0 * p0, p1 * p1, p2 * p2
    s01, s02, s12 = p0 * p1, p0 * p2, p1 * p2
    m00, m11, m22 = -s22 - s11, -s22 - s00, -s11 - s00
    return ((1.0 + k8 * m00, k8 * s01 - c * p2, k8 * s02 + c * p1),
            (k8 * s01 + c * p2, 1.0 + k8 * m11, k8 * s12 - c * p0),
            (k8 * s02 - c * p1, k8 * s12 + c * p0, 1.0 + k8 * m22))


def fast_up_in_body(p: BVec) -> BVec:
    """Return D(p) e3, the third column of attitude.mrp_to_dcm(p), on a batch."""
    p0, p1, p2 = p
    k8, c = _dcm_factors(p)
    return (k8 * (p0 * p2) + c * p1, k8 * (p1 * p2) - c * p0,
            1.0 + k8 * (-(p1 * p1) - p0 * p0))


def fast_sigma(p: BVec):
    """Return attitude.sigma(p) = (1 - p'p) I + 2 [p x] + 2 p p' on a batch."""
    p0, p1, p2 = p
    a = 1.0 - (p0 * p0 + p1 * p1 + p2 * p2)
    t01, t02, t12 = 2.0 * (p0 * p1), 2.0 * (p0 * p2), 2.0 * (p1 * p2)
    q0, q1, q2 = 2.0 * p0, 2.0 * p1, 2.0 * p2
    return ((a + 2.0 * (p0 * p0), t01 - q2, t02 + q1),
            (t01 + q2, a + 2.0 * (p1 * p1), t12 - q0),
            (t02 - q1, t12 + q0, a + 2.0 * (p2 * p2)))


def fast_sigma_inverse(p: BVec, sigma_p):
    """Return attitude.sigma_inverse(p) = Sigma(p)' / (1 + p'p)^2, given Sigma(p)."""
    q = 1.0 + dot(p, p)
    f = 1.0 / (q * q)
    return tuple(tuple(f * sigma_p[j][i] for j in range(3)) for i in range(3))


def fast_df1_dx1(x1: BVec, x2: BVec):
    """Return error_dynamics.df1_dx1 on a batch: 1/4 (-2 w p' - 2 [w x] + 2 p'w I + 2 p w')."""
    d2 = 2.0 * dot(x1, x2)
    outer21 = [[x2[i] * x1[j] for j in range(3)] for i in range(3)]
    outer12 = [[x1[i] * x2[j] for j in range(3)] for i in range(3)]
    # -2 [x2 x]: rows (0, 2 w2, -2 w1), (-2 w2, 0, 2 w0), (2 w1, -2 w0, 0)
    sk = ((None, -2.0 * -x2[2], -2.0 * x2[1]), (-2.0 * x2[2], None, -2.0 * -x2[0]),
          (-2.0 * -x2[1], -2.0 * x2[0], None))
    rows = []
    for i in range(3):
        row = []
        for j in range(3):
            a = -2.0 * outer21[i][j]
            b = 2.0 * outer12[i][j]
            if i == j:
                row.append(0.25 * (a + (d2 + b)))
            else:
                row.append(0.25 * ((a + sk[i][j]) + b))
        rows.append(tuple(row))
    return tuple(rows)


def _diagonal(m) -> Optional[Tuple[float, float, float]]:
    """Return the diagonal of the 3x3 float matrix m if every other entry is zero."""
    if all(m[i][j] == 0.0 for i in range(3) for j in range(3) if i != j):
        return m[0][0], m[1][1], m[2][2]
    return None


class FastPlant:
    """The plant's vector field (plant.dynamics, eq. 4, 8) on a batch, diagonal J fast."""

    def __init__(self, params):
        self.params = params
        self.j = _diagonal(params.inertia)
        self.j_inv = _diagonal(params.inertia_inv)
        if self.j is None or self.j_inv is None:
            self.j = self.j_inv = None
        self.mg = -params.mass * params.gravity

    def jw(self, w: BVec) -> BVec:
        if self.j is None:
            return matvec(self.params.inertia, w)
        j = self.j
        return (j[0] * w[0], j[1] * w[1], j[2] * w[2])

    def j_inv_times(self, v: BVec) -> BVec:
        if self.j_inv is None:
            return matvec(self.params.inertia_inv, v)
        j = self.j_inv
        return (j[0] * v[0], j[1] * v[1], j[2] * v[2])

    def drift(self, p: BVec, w: BVec) -> BVec:
        """Return J^-1 (l_b - w x J w) (plant.angular_acceleration with zero torque)."""
        gravity = scale(self.mg, cross(self.params.r_cm, fast_up_in_body(p)))
        return self.j_inv_times(sub(gravity, cross(w, self.jw(w))))

    def dynamics(self, t: float, x, u: BVec):
        """Return (dp/dt, dw/dt) with control u and the disturbance at t (plant.dynamics)."""
        p, w = x
        gravity = scale(self.mg, cross(self.params.r_cm, fast_up_in_body(p)))
        torque = add(u, self.params.disturbance.at(t))
        total = add(sub(gravity, cross(w, self.jw(w))), torque)
        return mrp_rate(p, w), self.j_inv_times(total)

    def apply_delta(self, e: ErrorState, v: BVec) -> BVec:
        """Return -Delta v = -4 J Sigma(x1)^-1 v (eq. 33; controllers._apply_delta)."""
        return scale(-4.0, self.jw(matvec(fast_sigma_inverse(e.x1, e.sigma), v)))


# --- error state (eq. 9-18) ------------------------------------------------------------------

def _is_zero(v) -> bool:
    return v[0] == 0.0 and v[1] == 0.0 and v[2] == 0.0


def batch_error_state(p: BVec, w: BVec, command: Command, plant: FastPlant,
                      previous: Optional[BVec] = None,
                      lift_limit: Optional[float] = None) -> Tuple[ErrorState, np.ndarray,
                                                                   np.ndarray]:
    """
    Return the regular-form error state of each trajectory, as `error_state` does.

    Also returns the per-trajectory (crossed, reanchor) flags of the 180 degree lift. A zero
    command attitude, rate or acceleration skips its products (D(0) = I exactly).
    """
    d_p = fast_mrp_to_dcm(p)
    if _is_zero(command.p):
        d_error = d_p
    else:
        d_error = matmul(d_p, transpose(mrp_to_dcm(command.p)))        # eq. (9)
    q = batch_dcm_to_mrp(d_error)                                        # eq. (10)
    x1, crossed, reanchor = batch_lift_mrp(q, previous, lift_limit)
    drift = plant.drift(p, w)
    if _is_zero(command.w) and _is_zero(command.w_dot):
        x2, f2 = w, drift
    else:
        w_c_body = matvec(d_error, command.w)
        x2 = sub(w, w_c_body)                                            # eq. (11)
        f2 = add(drift, sub(cross(x2, w_c_body), matvec(d_error, command.w_dot)))  # eq. (18)
    e = ErrorState(x1=x1, x2=x2, f1=mrp_rate(x1, x2), f2=f2, sigma=fast_sigma(x1),
                   df1_dx1=fast_df1_dx1(x1, x2))
    return e, crossed, reanchor


def true_error(p: BVec, command_p) -> BVec:
    """Return the short MRP of D(p) D(p_c)' (attitude.mrp_error), the error noise hides."""
    d_p = fast_mrp_to_dcm(p)
    return batch_dcm_to_mrp(d_p if _is_zero(command_p) else
                            matmul(d_p, transpose(mrp_to_dcm(command_p))))


# --- the laws (controllers, evaluated on arrays) ----------------------------------------------

_EXPONENTS: Dict[tuple, np.ndarray] = {}


def power(x: np.ndarray, a: float) -> np.ndarray:
    """
    Return x ** a by numpy's elementwise pow, as Python's float ** computes it where it can.

    numpy computes ``x ** 0.5`` (and a stride-0 exponent) as a square root, which can differ
    from pow() in the last bit; through a fractional power near zero (GFNTSMC's
    |xi'|^(2 - gamma2)) that bit would grow. An exponent array of x's own shape takes the C
    library's pow, except where numpy dispatches a SIMD pow of its own (AVX-512), which is
    one ulp off in about one result in twenty.
    """
    key = (x.shape, a)
    exponent = _EXPONENTS.get(key)
    if exponent is None:
        exponent = _EXPONENTS[key] = np.full(x.shape, a)
    return np.power(x, exponent)


def _exp(x):
    # A time shared by the whole batch (every row anchored at one t0) is one float: math.exp
    # rounds it as the scalar core does.
    return math.exp(x) if isinstance(x, float) else np.exp(x)


class ArrayMath:
    """`vec3.FloatMath` on arrays of shape (N,): the laws' and the summary's `xp` on a batch."""

    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(_exp)
    fabs = staticmethod(np.abs)
    copysign = staticmethod(np.copysign)
    power = staticmethod(power)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)


def anchor_rows(law, t: float, e: ErrorState, mask: np.ndarray) -> None:
    """Anchor the rows of `mask` at t (s(t) = 0 there); the other rows keep their anchor."""
    kept = {f.name: getattr(law, f.name) for f in fields(law) if f.name not in ('gains', 'xp')}
    law.anchor(t, e)
    for name, old in kept.items():
        new = getattr(law, name)
        if isinstance(new, tuple):
            setattr(law, name, tuple(np.where(mask, n, o) for n, o in zip(new, old)))
        else:
            setattr(law, name, np.where(mask, new, old))


# --- the loop --------------------------------------------------------------------------------

@dataclass
class BatchResult:
    """
    Per-trajectory outcome of a batch run.

    `metrics` holds arrays of length N: the `summary.METRIC_KEYS` (NaN where the scalar summary
    has None), crossings (180 degree passages of the attitude error), reanchors (lift limit
    exceeded: the law restarted). `series`, when recorded, maps t, p, w, x1, x2, s, u to
    arrays of shape (steps, N, 3) (t: (steps,)).
    """

    final_p: np.ndarray
    final_w: np.ndarray
    metrics: Dict[str, np.ndarray]
    steps: int
    wall_time_s: float
    series: Optional[Dict[str, np.ndarray]] = field(default=None, repr=False)

    @property
    def trajectory_steps_per_s(self) -> float:
        return self.final_p.shape[0] * self.steps / self.wall_time_s


def _check_initial(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or a.shape[0] == 0:
        raise ParameterError(f'{name} must be an array of shape (N, 3) with N >= 1, '
                             f'got shape {a.shape}')
    if not np.all(np.isfinite(a)):
        raise ParameterError(f'{name} must be finite (row {int(np.argmin(np.isfinite(a).all(1)))}'
                             ' is not)')
    return a


def simulate_batch(scenario: Scenario, p0, w0, settle_tol: float = SETTLE_TOL,
                   lift_limit: Optional[float] = None, record: bool = False,
                   progress: Optional[Callable[[int], None]] = None,
                   mark_time: Optional[float] = None,
                   first_noise_seed: Optional[int] = None) -> BatchResult:
    """
    Run N closed loops of `scenario` from the initial MRPs p0 and rates w0, each (N, 3).

    The loop is `simulation.simulate`'s: at t_k the law sees the state and the command as
    unit quaternions carry them, its torque is held over [t_k, t_k + dt] and the plant steps
    (Euler or RK4), the MRP switching to its shadow set when |p| > 1. `lift_limit` is the
    180 degree handling of `error_dynamics.lift_mrp` (None: eq. (10) as printed).
    `progress(k)` is called every 1000 steps. `mark_time` adds the metric
    attitude_error_at_mark, |x1| at the first step at or after it (the sweep's |x1(T)|).
    The scenario's perturbation applies as in the scalar core; row i's noise stream has the
    seed first_noise_seed + i (default: the perturbation's noise_seed + i).
    """
    p_arr, w_arr = _check_initial('p0', p0), _check_initial('w0', w0)
    if p_arr.shape != w_arr.shape:
        raise ParameterError(f'p0 and w0 must have the same shape, got {p_arr.shape} and '
                             f'{w_arr.shape}')
    n = p_arr.shape[0]
    plant, reference = scenario.plant, scenario.reference
    dt_ns = dt_nanoseconds(scenario.dt)
    dt = dt_ns * 1e-9
    steps = step_count(scenario.duration, scenario.dt)
    stepper = STEPPERS[scenario.integrator]
    law = scenario.controller.make_law(ArrayMath)
    summary = RunSummary(scenario.controller.gptsmc.T_c, settle_tol, ArrayMath)
    fast = FastPlant(plant)
    perturbation = scenario.perturbation
    actual = true_plant(plant, perturbation)
    moved = fast if actual is plant else FastPlant(actual)
    sensor = sensor_for(perturbation, n, first_noise_seed)
    actuator = Actuator(perturbation, (np.zeros(n),) * 3)
    x = (to_components(p_arr), to_components(w_arr))
    previous = None
    crossings = np.zeros(n, dtype=int)
    reanchors = np.zeros(n, dtype=int)
    at_mark = None
    names = ('p', 'w', 'x1', 'x2', 's', 'u', 'u_applied')
    series = {name: np.empty((steps, n, 3)) for name in names} if record else None
    start = time.perf_counter()
    for k in range(steps):
        t = k * dt_ns * 1e-9
        command = reference.at(t)
        seen = Command(p=via_quaternion(command.p), w=command.w, w_dot=command.w_dot)
        if sensor is None:
            p_seen, w_seen = batch_via_quaternion(x[0]), x[1]
        else:
            q, w_seen = sensor.measure(k, x[0], x[1])
            p_seen = batch_via_quaternion(batch_quat_to_mrp(q))
        e, crossed, reanchor = batch_error_state(p_seen, w_seen, seen, fast, previous,
                                                 lift_limit)
        if k == 0:
            law.anchor(t, e)
        elif reanchor.any():
            anchor_rows(law, t, e, reanchor)
        crossings += crossed
        reanchors += reanchor
        v, s = law.control(t, e)
        u_law = fast.apply_delta(e, v)
        u = actuator.apply(u_law)
        previous = e.x1
        summary.add(t, e.x1 if sensor is None else true_error(x[0], command.p), s, u)
        if at_mark is None and mark_time is not None and t >= mark_time - 1e-12:
            at_mark = norm(e.x1)
        if record:
            # Component by component: stacking the three arrays (from_components) costs five
            # times as much, 7 % of a recorded run of a small batch (N = 2).
            for name, value in (('p', x[0]), ('w', x[1]), ('x1', e.x1), ('x2', e.x2),
                                ('s', s), ('u', u_law), ('u_applied', u)):
                row = series[name][k]
                for c in range(3):
                    row[:, c] = value[c]
        p_new, w_new = stepper(lambda ts, y: moved.dynamics(ts, y, u), t, x, dt)
        x = (batch_short_mrp(p_new), w_new)
        if progress is not None and k % 1000 == 0:
            progress(k)
    wall = time.perf_counter() - start
    metrics = {key: np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
               for key, value in summary.metric_values().items()}
    metrics.update(crossings=crossings, reanchors=reanchors)
    if mark_time is not None:
        metrics['attitude_error_at_mark'] = np.full(n, np.nan) if at_mark is None else at_mark
    if record:
        series['t'] = np.arange(steps) * dt_ns * 1e-9
    return BatchResult(final_p=from_components(x[0]), final_w=from_components(x[1]),
                       metrics=metrics, steps=steps, wall_time_s=wall, series=series)
