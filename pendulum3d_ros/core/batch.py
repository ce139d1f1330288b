"""
Batch (vectorized) closed-loop simulator: N trajectories of one scenario at once.

The scalar core (`simulation.simulate`) is the reference. This module runs the same loop on
numpy arrays over the batch axis and calls the *same* functions: a batch vector is a tuple of
three arrays of shape (N,) (the layout of `vec3`, one array per component), and the attitude
math, the error state, the plant, its steppers, the three laws of `controllers` and the
metrics of `summary.RunSummary` take `ArrayMath` (numpy's sqrt, exp, pow, where and the
per-row branches) where the scalar core takes `vec3.FloatMath`. Only the per-row re-anchoring
of a law is the batch's own.

The results equal the scalar core's bit for bit where numpy's exp and power round as the C
library's, and not always elsewhere: with AVX-512 numpy dispatches its own, which can be one
ulp off, and the laws that are not Lipschitz (GFNTSMC's |xi'|^(1/2), the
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
from pendulum3d_ros.core.attitude import mrp_error, quat_to_mrp, via_quaternion
from pendulum3d_ros.core.config import Scenario
from pendulum3d_ros.core.controllers import apply_delta
from pendulum3d_ros.core.error_dynamics import Command, error_state, ErrorState
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.perturbation import Actuator, sensor_for, true_plant
from pendulum3d_ros.core.plant import step
from pendulum3d_ros.core.simulation import dt_nanoseconds, step_count
from pendulum3d_ros.core.summary import RunSummary, SETTLE_TOL
from pendulum3d_ros.core.vec3 import norm

BVec = Tuple[np.ndarray, np.ndarray, np.ndarray]


def to_components(a: np.ndarray) -> BVec:
    """Return the (N, 3) array `a` as three contiguous (N,) component arrays."""
    a = np.asarray(a, dtype=float)
    return (np.ascontiguousarray(a[:, 0]), np.ascontiguousarray(a[:, 1]),
            np.ascontiguousarray(a[:, 2]))


def from_components(v: BVec) -> np.ndarray:
    """Return three (N,) component arrays as one (N, 3) array."""
    return np.stack(np.broadcast_arrays(*v), axis=1).astype(float)


# --- the batch's xp -------------------------------------------------------------------------

_EXPONENTS: Dict[tuple, np.ndarray] = {}


def power(x: np.ndarray, a: float) -> np.ndarray:
    """
    Return x ** a by numpy's elementwise pow, as Python's float ** computes it where it can.

    numpy computes ``x ** 0.5`` (and a stride-0 exponent) as a square root, which can differ
    from pow() in the last bit; through a fractional power near zero (GFNTSMC's
    |xi'|^(2 - gamma2)) that bit would grow. An exponent array of x's own shape takes the C
    library's pow, except where numpy dispatches a SIMD pow of its own (AVX-512), which can
    be one ulp off.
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


def _rows(a, rows: np.ndarray, n: int):
    """Return the entries `rows` of every array of the nested tuple `a` (floats broadcast)."""
    if isinstance(a, tuple):
        return tuple(_rows(c, rows, n) for c in a)
    return np.broadcast_to(a, (n,))[rows]


class ArrayMath:
    """`vec3.FloatMath` on arrays of shape (N,): the core's `xp` on a batch."""

    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(_exp)
    fabs = staticmethod(np.abs)
    copysign = staticmethod(np.copysign)
    power = staticmethod(power)
    maximum = staticmethod(np.maximum)
    where = staticmethod(np.where)
    any_of = staticmethod(np.ndarray.any)

    @staticmethod
    def argmax(values) -> np.ndarray:
        """Return per row the index of the first largest of `values` (arrays of one shape)."""
        return np.argmax(np.stack(values), axis=0)

    @staticmethod
    def choose(index: np.ndarray, cases, *args):
        """Return per row the tuple of cases[index] (every case evaluated, then chosen)."""
        with np.errstate(invalid='ignore', divide='ignore'):
            values = [case(*args, ArrayMath) for case in cases]
        return tuple(np.choose(index, [v[m] for v in values]) for m in range(len(values[0])))

    @staticmethod
    def unless(ok: np.ndarray, value, route, arg):
        """Return `value` with route(arg) (evaluated on those rows only) where not ok."""
        rows = np.nonzero(~ok)[0]
        if not len(rows):
            return value
        patch = route(_rows(arg, rows, ok.shape[0]), ArrayMath)
        out = tuple(c.copy() if np.shape(c) == ok.shape else np.full(ok.shape, c)
                    for c in value)
        for c, p in zip(out, patch):
            c[rows] = p
        return out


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

    `metrics` holds arrays of length N: the fields of `run_report.Metrics` (NaN where the scalar
    summary has None), crossings (180 degree passages of the attitude error), reanchors (lift limit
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
    law = scenario.controller.make_law(ArrayMath)
    summary = RunSummary(scenario.controller.gptsmc.T_c, settle_tol, ArrayMath)
    perturbation = scenario.perturbation
    actual = true_plant(plant, perturbation)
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
            p_seen, w_seen = via_quaternion(x[0], ArrayMath), x[1]
        else:
            q, w_seen = sensor.measure(k, x[0], x[1])
            p_seen = via_quaternion(quat_to_mrp(q, ArrayMath), ArrayMath)
        e = error_state(p_seen, w_seen, seen, plant, previous, lift_limit, ArrayMath)
        if k == 0:
            law.anchor(t, e)
        elif np.any(e.reanchor):
            anchor_rows(law, t, e, e.reanchor)
        crossings += e.crossed
        reanchors += e.reanchor
        v, s = law.control(t, e)
        u_law = apply_delta(e, plant, v)
        u = actuator.apply(u_law)
        previous = e.x1
        summary.add(t, e.x1 if sensor is None else mrp_error(x[0], command.p, ArrayMath), s, u)
        if at_mark is None and mark_time is not None and t >= mark_time - 1e-12:
            at_mark = norm(e.x1, ArrayMath)
        if record:
            # Component by component: cheaper than stacking the three arrays (from_components).
            for name, value in (('p', x[0]), ('w', x[1]), ('x1', e.x1), ('x2', e.x2),
                                ('s', s), ('u', u_law), ('u_applied', u)):
                row = series[name][k]
                for c in range(3):
                    row[:, c] = value[c]
        x = step(t, x, u, dt, actual, scenario.integrator, xp=ArrayMath)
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
