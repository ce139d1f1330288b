"""
Studies of the predefined-time claim at scale: Monte Carlo, parameter sweeps, equal effort.

Everything runs on the batch engine (`batch.simulate_batch`) in chunks of trajectories. The
chunks go to a process pool on this machine by default, to a Dask cluster when a scheduler
address is given (`distributed.Client`), or run in this process (`workers=1`). Initial
conditions are drawn once, in the calling process, from the seed, so a result does not depend
on how it was split or where it ran.

The settling-time bound the design gives (README, "The predefined-time claim at scale"): for
t >= T the global term of eq. (27) is gone, and s = 0 leaves sigma(x1) = 0 (eq. 28), that is
x1' = -g_p1(x1), the system of eq. (23). Along it r = |x1| obeys
r' = -exp(r^p) r^(1 - p) / (T_c p), so going from r0 to r1 < r0 takes
T_c (exp(-r1^p) - exp(-r0^p)). Hence a run settles (|x1| < tol) by

    t_s <= T + T_c (exp(-tol^p1) - exp(-|x1(T)|^p1))  <  T + T_c exp(-tol^p1),

which exceeds T_c as soon as T > T_c (1 - exp(-tol^p1)): "within T_c" is not what the
design guarantees, the sweep over T shows where it stops holding.
"""

from __future__ import annotations

import concurrent.futures
from dataclasses import dataclass
import math
import os
import re
import sys
import time
from typing import Callable, List, Optional, Sequence

import numpy as np
from pendulum3d_ros.core.batch import simulate_batch
from pendulum3d_ros.core.config import load_scenario, Scenario
from pendulum3d_ros.core.controllers import ControllerConfig, ControllerKind, parse_enum
from pendulum3d_ros.core.error_dynamics import DEFAULT_LIFT_LIMIT
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.core.summary import SETTLE_TOL

# A run whose |s| ever exceeds this has lost the sliding mode: ten times the largest |s| the
# boundary layer (epsilon = 1e-3) leaves under the paper's disturbance in any run we made.
SLIDING_LOST = 1e-2
DEFAULT_CHUNK_MAX = 2000
# Below about this many trajectories per chunk numpy's per-call overhead dominates.
CHUNK_MIN = 250
_SCHEDULER = re.compile(r'^(tcp|tls|inproc|ucx)://[^\s/]+(:\d+)?/?$')


# --- initial conditions ----------------------------------------------------------------------

def initial_conditions(n: int, seed: int, omega_max: float = 1.0):
    """
    Return (p0, w0), each (n, 3): attitudes uniform on SO(3), body rates uniform in [-W, W]^3.

    The attitudes are scipy's `Rotation.random` as short MRPs (scipy's MRP is the package's,
    see attitude.py); one numpy Generator seeded with `seed` draws both.
    """
    from scipy.spatial.transform import Rotation

    n = int(n)
    if n < 1:
        raise ParameterError(f'n must be >= 1, got {n}')
    if not (math.isfinite(omega_max) and omega_max >= 0.0):
        raise ParameterError(f'omega-max must be a finite number >= 0, got {omega_max!r}')
    rng = np.random.default_rng(seed)
    p0 = Rotation.random(n, random_state=rng).as_mrp().reshape(n, 3)
    w0 = rng.uniform(-omega_max, omega_max, (n, 3))
    return p0, w0


# --- running chunks --------------------------------------------------------------------------

@dataclass(frozen=True)
class Chunk:
    """One piece of work: a scenario and the initial conditions of some of its runs."""

    scenario: Scenario
    p0: np.ndarray
    w0: np.ndarray
    settle_tol: float
    lift_limit: Optional[float]
    mark_time: Optional[float] = None
    first_row: int = 0          # of the whole batch: row i's noise seed is noise_seed + i


def run_chunk(chunk: Chunk) -> dict:
    """Run one chunk on the batch engine; return its metrics and timing (picklable)."""
    result = simulate_batch(chunk.scenario, chunk.p0, chunk.w0, settle_tol=chunk.settle_tol,
                            lift_limit=chunk.lift_limit, mark_time=chunk.mark_time,
                            first_noise_seed=chunk.scenario.perturbation.noise_seed
                            + chunk.first_row)
    return {'metrics': result.metrics, 'wall_time_s': result.wall_time_s,
            'trajectory_steps': result.steps * len(chunk.p0)}


def check_scheduler(address: Optional[str]) -> Optional[str]:
    """Return a Dask scheduler address as given, or raise ParameterError naming the form."""
    if address is None:
        return None
    if not _SCHEDULER.match(address):
        raise ParameterError(f'--scheduler must be a Dask scheduler address such as '
                             f'tcp://HOST:PORT, got {address!r}')
    return address


class Runner:
    """
    Maps a function over work items: in a process pool, on a Dask cluster, or in-process.

    `workers` None means one process per core (os.cpu_count()); 1 means this process.
    `progress` shows a tqdm bar on stderr. `chunk_size` fixes the trajectories per chunk
    (default: `chunk_sizes`).
    """

    def __init__(self, workers: Optional[int] = None, scheduler: Optional[str] = None,
                 progress: bool = True, chunk_size: Optional[int] = None):
        if workers is not None and int(workers) < 1:
            raise ParameterError(f'workers must be >= 1, got {workers}')
        if chunk_size is not None and int(chunk_size) < 1:
            raise ParameterError(f'chunk_size must be >= 1, got {chunk_size}')
        self.chunk_size = None if chunk_size is None else int(chunk_size)
        self.scheduler = check_scheduler(scheduler)
        self.workers = int(workers) if workers is not None else (os.cpu_count() or 1)
        self.progress = progress

    @property
    def parallelism(self) -> int:
        return self.workers

    def _bar(self, total: int, desc: str):
        from tqdm import tqdm
        return tqdm(total=total, desc=desc, unit='chunk', file=sys.stderr,
                    disable=not self.progress, leave=False)

    def run_all(self, fn: Callable, items: Sequence, desc: str = '') -> List:
        """Return [fn(item) for item in items], in order, computed where the runner says."""
        items = list(items)
        results: List = [None] * len(items)
        with self._bar(len(items), desc) as bar:
            if self.scheduler is not None:
                from distributed import as_completed, Client
                with Client(self.scheduler) as client:
                    futures = client.map(fn, items, pure=False)
                    index = {f.key: i for i, f in enumerate(futures)}
                    for future in as_completed(futures):
                        results[index[future.key]] = future.result()
                        bar.update()
            elif self.workers == 1 or len(items) == 1:
                for i, item in enumerate(items):
                    results[i] = fn(item)
                    bar.update()
            else:
                with concurrent.futures.ProcessPoolExecutor(
                        max_workers=min(self.workers, len(items))) as pool:
                    futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
                    for future in concurrent.futures.as_completed(futures):
                        results[futures[future]] = future.result()
                        bar.update()
        return results


def chunk_sizes(n: int, parallelism: int, chunk_max: int = DEFAULT_CHUNK_MAX) -> List[int]:
    """Split n runs into near-equal chunks: two per worker, of CHUNK_MIN to chunk_max runs."""
    pieces = max(min(2 * parallelism, math.ceil(n / CHUNK_MIN)), math.ceil(n / chunk_max), 1)
    base, extra = divmod(n, pieces)
    return [base + (1 if i < extra else 0) for i in range(pieces)]


def run_batch(scenario: Scenario, p0, w0, runner: Runner, settle_tol: float = SETTLE_TOL,
              lift_limit: Optional[float] = DEFAULT_LIFT_LIMIT,
              mark_time: Optional[float] = None, desc: str = '') -> dict:
    """Run all initial conditions in chunks; return the joined metrics, wall time, rate."""
    p0, w0 = np.asarray(p0, float), np.asarray(w0, float)
    chunks, start = [], 0
    if runner.chunk_size is None:
        sizes = chunk_sizes(len(p0), runner.parallelism)
    else:
        sizes = [min(runner.chunk_size, len(p0) - i)
                 for i in range(0, len(p0), runner.chunk_size)]
    for size in sizes:
        chunks.append(Chunk(scenario, p0[start:start + size], w0[start:start + size],
                            settle_tol, lift_limit, mark_time, start))
        start += size
    began = time.perf_counter()
    parts = runner.run_all(run_chunk, chunks, desc=desc)
    wall = time.perf_counter() - began
    metrics = {key: np.concatenate([part['metrics'][key] for part in parts])
               for key in parts[0]['metrics']}
    steps = sum(part['trajectory_steps'] for part in parts)
    return {'metrics': metrics, 'wall_time_s': wall, 'trajectory_steps': steps,
            'trajectory_steps_per_s': steps / wall if wall > 0 else None,
            'engine_wall_time_s': sum(part['wall_time_s'] for part in parts)}


# --- summaries -------------------------------------------------------------------------------

def _number(value) -> Optional[float]:
    """Return a float for JSON, None for NaN/inf (never settled)."""
    value = float(value)
    return value if math.isfinite(value) else None


def settling_summary(settling: np.ndarray) -> dict:
    """Return median, p90, p99, max of settling times; a never-settled run counts as +inf."""
    t = np.where(np.isnan(settling), np.inf, settling)
    return {'median': _number(np.percentile(t, 50, method='higher')),
            'p90': _number(np.percentile(t, 90, method='higher')),
            'p99': _number(np.percentile(t, 99, method='higher')),
            'max': _number(np.max(t))}


def montecarlo_summary(outcome: dict, T_c: float) -> dict:
    """Return the per-controller keys of `pendulum3d study montecarlo --json`."""
    m = outcome['metrics']
    settling = m['settling_time_s']
    never = np.isnan(settling)
    tv = m['torque_tv_after_settle']
    tv = tv[np.isfinite(tv)]
    return {
        'n': int(len(settling)),
        'settling_time_s': settling_summary(settling),
        'over_tc': int(np.sum(never | (np.nan_to_num(settling, nan=np.inf) > T_c))),
        'never_settled': int(np.sum(never)),
        'peak_torque_norm': {'median': _number(np.median(m['peak_torque_norm'])),
                             'max': _number(np.max(m['peak_torque_norm']))},
        'shadow_switches': int(np.sum(m['crossings'] > 0)),
        'reanchors': int(np.sum(m['reanchors'])),
        'sliding_lost': int(np.sum(m['max_sliding_norm'] > SLIDING_LOST)),
        'max_sliding_norm': _number(np.max(m['max_sliding_norm'])),
        'final_attitude_error_max': _number(np.max(m['final_attitude_error'])),
        'torque_tv_after_settle': {'median': _number(np.median(tv)) if len(tv) else None,
                                   'max': _number(np.max(tv)) if len(tv) else None},
        'wall_time_s': outcome['wall_time_s'],
        'trajectory_steps_per_s': outcome['trajectory_steps_per_s'],
    }


def controller_names(choice: str) -> List[str]:
    """Return the laws named by --controller (one of them or all)."""
    if choice == 'all':
        return [k.value for k in ControllerKind]
    return [parse_enum(ControllerKind, 'controller', choice).value]


def study_scenario(controller: str, duration: float = 10.0, parameters: Optional[dict] = None,
                   integrator: str = 'euler', dt: Optional[float] = None,
                   scenario: str = 'upright') -> Scenario:
    """Return a scenario (default upright: p = 0 command, the paper's gains) for a law."""
    return load_scenario(scenario, controller=controller, duration=duration,
                         integrator=integrator, dt=dt, parameters=parameters or {})


def montecarlo(controllers: Sequence[str], n: int, seed: int, runner: Runner,
               omega_max: float = 1.0, duration: float = 10.0,
               parameters: Optional[dict] = None, settle_tol: float = SETTLE_TOL,
               lift_limit: Optional[float] = DEFAULT_LIFT_LIMIT, *,
               scenario: str = 'upright') -> dict:
    """Return {'controllers': {name: summary}, ...} and the raw settling times per law."""
    p0, w0 = initial_conditions(n, seed, omega_max)
    report = {'n': int(n), 'seed': seed, 'omega_max': omega_max, 'duration': duration,
              'settle_tol': settle_tol, 'lift_limit': lift_limit, 'controllers': {}}
    if scenario != 'upright':
        report['scenario'] = scenario
    raw = {}
    for name in controllers:
        loaded = study_scenario(name, duration, parameters, scenario=scenario)
        outcome = run_batch(loaded, p0, w0, runner, settle_tol, lift_limit,
                            desc=f'montecarlo {name}')
        report['controllers'][name] = montecarlo_summary(outcome, loaded.controller.gptsmc.T_c)
        raw[name] = outcome['metrics']
    report['T_c'] = study_scenario(controllers[0], duration, parameters,
                                   scenario=scenario).controller.gptsmc.T_c
    gains = study_scenario('gptsmc', duration, parameters, scenario=scenario).controller.gptsmc
    report['bound_sup_s'] = design_bound_sup(gains.T, gains.T_c, gains.p1, settle_tol)
    return {'report': report, 'raw': raw}


# --- the design's bound and the sweep ---------------------------------------------------------

def design_bound(T: float, T_c: float, p1: float, tol: float, x1_norm_at_T):
    """Return T + T_c (exp(-tol^p1) - exp(-|x1(T)|^p1)) (T where |x1(T)| <= tol already)."""
    r = np.asarray(x1_norm_at_T, dtype=float)
    bound = T + T_c * (math.exp(-tol ** p1) - np.exp(-np.power(np.maximum(r, tol), p1)))
    return bound


def design_bound_sup(T: float, T_c: float, p1: float, tol: float) -> float:
    """Return the bound over every start: T + T_c exp(-tol^p1)."""
    return T + T_c * math.exp(-tol ** p1)


def parse_values(text: str) -> List[float]:
    """Return the floats of '0.2,0.8,1.6' or raise ParameterError."""
    try:
        values = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise ParameterError(f'--values must be numbers separated by commas, got {text!r}') \
            from None
    if not values:
        raise ParameterError('--values is empty')
    return values


def sweep(param: str, values: Sequence[float], n: int, seed: int, runner: Runner,
          omega_max: float = 1.0, duration: float = 10.0,
          parameters: Optional[dict] = None, settle_tol: float = SETTLE_TOL,
          lift_limit: Optional[float] = DEFAULT_LIFT_LIMIT) -> dict:
    """
    Return {'param', 'rows': [...]}: the law of `param`'s group run with each value.

    Each row has n, over_tc, settling_time_s {median, max} and, for GPTSMC parameters,
    bound_s: the design's bound for the worst run (largest |x1(T)|), bound_sup_s over
    every start and over_bound, the runs settling after their own bound.
    """
    group = param.partition('.')[0]
    controller = parse_enum(ControllerKind, f'--param {param!r} (its law)', group).value
    p0, w0 = initial_conditions(n, seed, omega_max)
    rows = []
    for value in values:
        values_set = {**(parameters or {}), param: value}
        scenario = study_scenario(controller, duration, values_set)   # validates the value
        gains = scenario.controller.gptsmc
        T_c = gains.T_c
        mark = gains.T if controller == 'gptsmc' else None
        outcome = run_batch(scenario, p0, w0, runner, settle_tol, lift_limit, mark,
                            desc=f'{param}={value:g}')
        m = outcome['metrics']
        settling = m['settling_time_s']
        summary = settling_summary(settling)
        row = {'value': value, 'n': int(n),
               'over_tc': int(np.sum(np.nan_to_num(settling, nan=np.inf) > T_c)),
               'never_settled': int(np.sum(np.isnan(settling))),
               'settling_time_s': {'median': summary['median'], 'max': summary['max']},
               'T_c': T_c, 'wall_time_s': outcome['wall_time_s']}
        if mark is not None:
            bounds = design_bound(gains.T, T_c, gains.p1, settle_tol,
                                  m['attitude_error_at_mark'])
            row['bound_s'] = float(np.max(bounds))
            row['bound_sup_s'] = design_bound_sup(gains.T, T_c, gains.p1, settle_tol)
            # 2 dt of slack: the bound is for the continuous loop, runs are sampled at dt.
            late = np.nan_to_num(settling, nan=np.inf) > bounds + 2 * scenario.dt
            row['over_bound'] = int(np.sum(late))
        else:
            row['bound_s'] = None
        rows.append(row)
    return {'param': param, 'seed': seed, 'omega_max': omega_max, 'settle_tol': settle_tol,
            'duration': duration, 'rows': rows}


# --- equal-effort comparison ------------------------------------------------------------------

# The gain each law is tuned with, the one that sets its speed (and the peak torque grows
# with it): GSMC's surface slope c (with lam alone it cannot settle faster than
# ln(|x10| / tol) / c), GFNTSMC's transient rate lam, GPTSMC's predefined time T_c.
EFFORT_GAIN = {'gsmc': 'gsmc.c', 'gfntsmc': 'gfntsmc.lam', 'gptsmc': 'gptsmc.T_c'}
EFFORT_RANGE = {'gsmc.c': (0.05, 50.0), 'gfntsmc.lam': (0.05, 50.0),
                'gptsmc.T_c': (1.0, 12.0)}


def _run_summary(args) -> dict:
    """Run one scalar scenario (picklable helper): its summary plus the effort integrals."""
    scenario_name, controller, parameters, duration, settle_tol = args
    scenario = load_scenario(scenario_name, controller=controller, duration=duration,
                             parameters=parameters)
    result = simulate(scenario, settle_tol=settle_tol)
    u = np.asarray(result.series.u)
    summary = dict(result.summary)
    summary['energy_u2'] = float(np.sum(np.einsum('ij,ij->i', u, u)) * scenario.dt)
    summary['torque_tv'] = float(np.sum(np.linalg.norm(np.diff(u, axis=0), axis=1)))
    summary['parameters'] = parameters
    return summary


def tune_to_peak(scenario_name: str, controller: str, target: float, duration: float,
                 settle_tol: float, rel_tol: float = 0.01, iterations: int = 40,
                 step: float = 1.1) -> dict:
    """
    Return the run of `controller` whose peak |u| equals `target` within rel_tol.

    The peak torque is not monotonic in the gain (upright, GSMC: 61.8, 60.5, 59.4 and 83 N m
    at c = 1.2, 1.6, 2.0 and 3.0; a law slow enough swings through the horizontal, where
    gravity alone needs m g |r_cm| = 66 N m), so the search walks out from the law's default
    gain both ways, by factors of `step`, until the peak crosses the target between two
    neighbouring gains, and bisects that bracket on a log scale: the solution nearest the
    default tuning (upwards first on a tie). Raises ParameterError when EFFORT_RANGE holds no
    crossing.
    """
    name = EFFORT_GAIN[controller]
    low_limit, high_limit = EFFORT_RANGE[name]
    group, _, key = name.partition('.')
    default = float(getattr(getattr(ControllerConfig(), group), key))
    cache = {}

    def run(log_gain):
        if log_gain not in cache:
            cache[log_gain] = _run_summary((scenario_name, controller,
                                            {name: math.exp(log_gain)}, duration, settle_tol))
        return cache[log_gain]

    def below(log_gain):
        return run(log_gain)['peak_torque_norm'] < target

    origin, h = math.log(default), math.log(step)
    bracket = None
    for k in range(1, 200):
        for sign in (1, -1):
            outer, inner = origin + sign * k * h, origin + sign * (k - 1) * h
            if not math.log(low_limit) <= outer <= math.log(high_limit):
                continue
            if below(outer) != below(inner):
                bracket = (inner, outer)
                break
        exhausted = min(origin + k * h - math.log(high_limit),
                        math.log(low_limit) - origin + k * h) > 0.0
        if bracket is not None or exhausted:
            break
    if bracket is None:
        raise ParameterError(f'{controller}: peak |u| {target:.2f} N m is not reached over '
                             f'{name} in {EFFORT_RANGE[name]}')
    a, b = bracket
    best = min((run(a), run(b)), key=lambda r: abs(r['peak_torque_norm'] - target))
    a_below = below(a)
    for _ in range(iterations):
        if abs(best['peak_torque_norm'] - target) <= rel_tol * target:
            break
        middle = 0.5 * (a + b)
        if below(middle) == a_below:
            a = middle
        else:
            b = middle
        if abs(run(middle)['peak_torque_norm'] - target) < \
                abs(best['peak_torque_norm'] - target):
            best = run(middle)
    best = dict(best)
    best['tuned_gain'] = {name: best['parameters'][name]}
    best['peak_error_rel'] = abs(best['peak_torque_norm'] - target) / target
    return best


def _tune_task(args):
    return tune_to_peak(*args)


COMPARE_KEYS = ('settling_time_s', 'final_attitude_error', 'energy_u2', 'torque_tv',
                'torque_tv_after_settle', 'peak_torque_norm')


def compare(runner: Runner, scenarios: Sequence[str] = ('upright', 'tracking'),
            duration: float = 10.0, settle_tol: float = SETTLE_TOL,
            pareto_points: int = 7) -> dict:
    """
    Return the equal-peak-torque comparison and the Pareto data (settling vs peak |u|).

    Per scenario the GPTSMC runs with the paper's gains; each rival's EFFORT_GAIN is bisected
    until its peak |u| is the GPTSMC's within 1 %. The Pareto data run each law over its
    EFFORT_RANGE on the upright scenario.
    """
    reference = runner.run_all(_run_summary,
                               [(s, 'gptsmc', {}, duration, settle_tol) for s in scenarios],
                               desc='compare reference')
    tasks = [(s, law, ref['peak_torque_norm'], duration, settle_tol)
             for s, ref in zip(scenarios, reference) for law in ('gsmc', 'gfntsmc')]
    tuned = runner.run_all(_tune_task, tasks, desc='compare tuning')
    table = {}
    for s, ref in zip(scenarios, reference):
        table[s] = {'gptsmc': {k: ref[k] for k in COMPARE_KEYS}}
        table[s]['gptsmc']['tuned_gain'] = None
    for (s, law, _, _, _), run in zip(tasks, tuned):
        entry = {k: run[k] for k in COMPARE_KEYS}
        entry['tuned_gain'] = run['tuned_gain']
        entry['peak_error_rel'] = run['peak_error_rel']
        table[s][law] = entry
    pareto_tasks = []
    for law, name in EFFORT_GAIN.items():
        low, high = EFFORT_RANGE[name]
        for g in np.geomspace(low if law == 'gptsmc' else 0.3, high if law == 'gptsmc' else 12.0,
                              pareto_points):
            pareto_tasks.append(('upright', law, {name: float(g)}, duration, settle_tol))
    pareto_runs = runner.run_all(_run_summary, pareto_tasks, desc='compare pareto')
    pareto = {}
    for (_, law, params, _, _), run in zip(pareto_tasks, pareto_runs):
        pareto.setdefault(law, []).append({'gain': params, 'settling_time_s':
                                           run['settling_time_s'],
                                           'peak_torque_norm': run['peak_torque_norm']})
    return {'duration': duration, 'settle_tol': settle_tol, 'scenarios': table,
            'pareto': pareto}
