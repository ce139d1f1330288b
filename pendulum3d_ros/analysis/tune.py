"""
Gains for a user's own specification: `pendulum3d study tune`.

The specification (`Spec`): settle (|x1| below the tolerance, for good) within X seconds for
a fraction F of N seeded random starts (those of `study montecarlo`), under the scenario's
disturbance, with the applied torque saturated to |u| <= U (``perturbation.saturation``, as
`study robustness` applies it) and, optionally, the torque's total variation after settling
at most V. A start meets it when all of these hold for it.

The search is scipy's differential evolution, seeded, over each law's gains (`SPACES`): ranges
inside the parameter definitions' and the design's constraints built into the coordinates
(GPTSMC: T = f T_c with 0 < f < 1, so T_c > T; 0 < p1 < 1/2; GFNTSMC: gamma1 = gamma2 + d,
d > 0, 1 < gamma2 < 2), positive gains on a log scale. Each generation's population is one
map over the study runner (a process pool or a Dask cluster, `study.Runner`), each candidate
a batch of the first `search_n` starts on the batch engine, simulated up to X plus a margin
only. The objective is the fraction of those starts that meet the specification (maximized),
with the mean settling time as a tie-break. The best candidate, and the scenario's own gains
for comparison, are then run on all N starts for the full duration: those are the figures
reported, and the fraction there decides whether the specification is met.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
import sys
from typing import Dict, List, Optional, Tuple

import numpy as np
from pendulum3d_ros.analysis.study import (initial_conditions, montecarlo_summary, run_batch,
                                           Runner, study_scenario)
from pendulum3d_ros.core.config import scenario_path
from pendulum3d_ros.core.controllers import flat_values
from pendulum3d_ros.core.error_dynamics import DEFAULT_LIFT_LIMIT
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.node_param_table import by_name
from pendulum3d_ros.core.summary import SETTLE_TOL
import yaml

#: A gain's search coordinate: (name, low, high, log scale). Derived gains are decoded below.
Dim = Tuple[str, float, float, bool]

SPACES: Dict[str, Tuple[Dim, ...]] = {
    'gptsmc': (('T_c', 0.5, 20.0, True), ('p1', 0.05, 0.49, False),
               ('T_fraction', 0.02, 0.95, False), ('kappa', 0.05, 5.0, True),
               ('epsilon', 1e-4, 0.1, True), ('delta', 1e-9, 1e-3, True)),
    'gsmc': (('c', 0.05, 50.0, True), ('lam', 0.05, 50.0, True), ('kappa', 0.05, 5.0, True),
             ('epsilon', 1e-4, 0.1, True)),
    'gfntsmc': (('k1', 0.05, 20.0, True), ('k2', 0.05, 20.0, True),
                ('gamma2', 1.05, 1.95, False), ('gamma_gap', 0.05, 3.0, False),
                ('lam', 0.05, 50.0, True), ('kappa', 0.05, 5.0, True),
                ('epsilon', 1e-4, 0.1, True)),
}


@dataclass(frozen=True)
class Spec:
    """What the tuned gains must achieve, and how hard to search for them."""

    controller: str
    scenario: str = 'upright'
    settle_within: float = 4.0          # X [s]
    fraction: float = 1.0               # F of the starts
    saturation: float = 0.0             # U [N m], 0: none
    tv_max: Optional[float] = None      # V [N m], None: no bound
    parameters: Dict[str, object] = field(default_factory=dict)   # --set

    def __post_init__(self):
        if self.controller not in SPACES:
            raise ParameterError(f'--controller must be one of {", ".join(SPACES)}, got '
                                 f'{self.controller!r}')
        if not (math.isfinite(self.settle_within) and self.settle_within > 0.0):
            raise ParameterError(f'--settle-within must be a time > 0 [s], got '
                                 f'{self.settle_within!r}')
        if not 0.0 < self.fraction <= 1.0:
            raise ParameterError(f'--fraction must lie in (0, 1], got {self.fraction!r}')
        if not (math.isfinite(self.saturation) and self.saturation >= 0.0):
            raise ParameterError(f'--saturation must be >= 0 [N m], got {self.saturation!r}')
        if self.tv_max is not None and not self.tv_max >= 0.0:
            raise ParameterError(f'--tv-max must be >= 0 [N m], got {self.tv_max!r}')

    def run_parameters(self, gains: Optional[dict] = None) -> dict:
        """Return the --set values of a run under this specification with `gains`."""
        values = dict(self.parameters)
        if self.saturation > 0.0:
            values['perturbation.saturation'] = float(self.saturation)
        values.update(gains or {})
        return values


@dataclass(frozen=True)
class Search:
    """The search's effort: starts, generations, population, seeds, time window."""

    n: int = 1000                 # starts of the final figures
    search_n: int = 64            # the first this many starts during the search
    seed: int = 0                 # of the starts and of the evolution
    generations: int = 10
    popsize: int = 5              # per gain, as scipy counts it
    margin: float = 1.0           # [s] simulated past X while searching
    duration: float = 10.0        # [s] of the final runs
    omega_max: float = 1.0
    settle_tol: float = SETTLE_TOL
    lift_limit: Optional[float] = DEFAULT_LIFT_LIMIT


def decode(controller: str, x) -> Dict[str, float]:
    """Return the {'law.gain': value} of search coordinates `x` (one candidate)."""
    values = {}
    for (name, _, _, log), v in zip(SPACES[controller], x):
        values[name] = math.exp(v) if log else float(v)
    if controller == 'gptsmc':
        values['T'] = values.pop('T_fraction') * values['T_c']
    if controller == 'gfntsmc':
        values['gamma1'] = values['gamma2'] + values.pop('gamma_gap')
    return {f'{controller}.{k}': v for k, v in values.items()}


def encode(controller: str, gains: Dict[str, float]) -> List[float]:
    """Return the search coordinates of `gains` ({'law.gain': value}), clipped to the box."""
    g = {k.partition('.')[2]: float(v) for k, v in gains.items()}
    if controller == 'gptsmc':
        g['T_fraction'] = g['T'] / g['T_c']
    if controller == 'gfntsmc':
        g['gamma_gap'] = g['gamma1'] - g['gamma2']
    x = []
    for name, low, high, log in SPACES[controller]:
        v = min(max(g[name], low), high)
        x.append(math.log(v) if log else v)
    return x


def bounds(controller: str) -> List[Tuple[float, float]]:
    """Return the box of the search coordinates, checked against the parameters' ranges."""
    known = by_name('controller')
    out = []
    for name, low, high, log in SPACES[controller]:
        param = known.get(f'{controller}.{name}')
        if param is not None and param.low is not None and not param.low <= low < high \
                <= param.high:
            raise ParameterError(f'search range of {param.name} [{low:g}, {high:g}] leaves its '
                                 f'definition [{param.low:g}, {param.high:g}]')
        out.append((math.log(low), math.log(high)) if log else (low, high))
    return out


def law_gains(controller: str, scenario) -> Dict[str, float]:
    """Return the scenario's own gains of `controller` as {'law.gain': value} (searched ones)."""
    flat = flat_values(scenario.controller)
    names = set(decode(controller, [lo for lo, _ in bounds(controller)]))
    return {k: float(v) for k, v in flat.items() if k in names}


def meets(metrics: dict, spec: Spec) -> np.ndarray:
    """Return per start whether it meets the specification (settled within X, TV bound)."""
    settling = np.nan_to_num(metrics['settling_time_s'], nan=np.inf)
    ok = settling <= spec.settle_within
    if spec.tv_max is not None:
        tv = np.nan_to_num(metrics['torque_tv_after_settle'], nan=np.inf)
        ok &= tv <= spec.tv_max
    return ok


def _evaluate(task) -> dict:
    """Run one candidate on the search's starts (picklable): the metrics the objective needs."""
    spec, search, gains, p0, w0 = task
    from pendulum3d_ros.core.batch import simulate_batch
    scenario = study_scenario(spec.controller, spec.settle_within + search.margin,
                              spec.run_parameters(gains), scenario=spec.scenario)
    m = simulate_batch(scenario, p0, w0, settle_tol=search.settle_tol,
                       lift_limit=search.lift_limit).metrics
    return {k: m[k] for k in ('settling_time_s', 'torque_tv_after_settle')}


def objective(metrics: dict, spec: Spec) -> float:
    """Return minus the fraction meeting the spec, plus a tie-break (mean settling / X)."""
    settling = np.nan_to_num(metrics['settling_time_s'], nan=np.inf)
    late = np.minimum(settling / spec.settle_within, 2.0)
    return -float(np.mean(meets(metrics, spec))) + 1e-3 * float(np.mean(late))


def search_gains(spec: Spec, search: Search, runner: Runner, progress: bool = True) -> dict:
    """Return {'gains', 'objective', 'history', ...}: differential evolution over the gains."""
    from scipy.optimize import differential_evolution
    from tqdm import tqdm

    p0, w0 = initial_conditions(search.n, search.seed, search.omega_max)
    p0, w0 = p0[:search.search_n], w0[:search.search_n]
    box = bounds(spec.controller)
    own = law_gains(spec.controller, study_scenario(spec.controller, scenario=spec.scenario,
                                                    parameters=spec.run_parameters()))
    history = []
    quiet = replace_runner(runner)

    def batched(x):
        candidates = [decode(spec.controller, column) for column in np.asarray(x).T]
        tasks = [(spec, search, gains, p0, w0) for gains in candidates]
        results = quiet.run_all(_evaluate, tasks)
        values = np.array([objective(r, spec) for r in results])
        history.extend({'gains': g, 'fraction': float(np.mean(meets(r, spec)))}
                       for g, r in zip(candidates, results))
        return values

    bar = tqdm(total=search.generations, desc=f'tune {spec.controller}', unit='generation',
               file=sys.stderr, disable=not progress, leave=False)

    def each_generation(intermediate_result):
        bar.update()
        bar.set_postfix(best=f'{-intermediate_result.fun:.3f}')

    with bar:
        result = differential_evolution(
            batched, box, seed=search.seed, maxiter=search.generations,
            popsize=search.popsize, vectorized=True, updating='deferred', polish=False,
            x0=encode(spec.controller, own), tol=0.0, callback=each_generation)
    return {'gains': decode(spec.controller, result.x), 'objective': float(result.fun),
            'evaluations': len(history), 'generations': int(result.nit),
            'search_fraction': max(h['fraction'] for h in history), 'own_gains': own}


def replace_runner(runner: Runner) -> Runner:
    """Return `runner` without its per-map progress bar (the search shows generations)."""
    quiet = Runner(workers=runner.workers, scheduler=runner.scheduler, progress=False,
                   chunk_size=runner.chunk_size)
    return quiet


def verify(spec: Spec, search: Search, runner: Runner, gains: dict, label: str) -> dict:
    """Run `gains` on all N starts for the full duration: the Monte Carlo summary and more."""
    p0, w0 = initial_conditions(search.n, search.seed, search.omega_max)
    scenario = study_scenario(spec.controller, search.duration, spec.run_parameters(gains),
                              scenario=spec.scenario)
    outcome = run_batch(scenario, p0, w0, runner, search.settle_tol, search.lift_limit,
                        desc=label)
    m = outcome['metrics']
    summary = montecarlo_summary(outcome, spec.settle_within)
    summary['fraction_meeting_spec'] = float(np.mean(meets(m, spec)))
    summary['first_start'] = {'p0': [float(v) for v in p0[0]], 'w0': [float(v) for v in w0[0]],
                              **{k: _finite(m[k][0]) for k in
                                 ('settling_time_s', 'peak_torque_norm',
                                  'torque_tv_after_settle', 'final_attitude_error')}}
    return summary


def _finite(value) -> Optional[float]:
    value = float(value)
    return value if math.isfinite(value) else None


def missed(spec: Spec, summary: dict) -> Optional[str]:
    """Return what the verified figures miss of the specification, or None."""
    got = summary['fraction_meeting_spec']
    if got >= spec.fraction:
        return None
    tv = f' and TV after settling <= {spec.tv_max:g} N m' if spec.tv_max is not None else ''
    return (f'{got:.3f} of {summary["n"]} starts settle within {spec.settle_within:g} s{tv}, '
            f'the specification asks {spec.fraction:g}')


def tune(spec: Spec, search: Search, runner: Runner, progress: bool = True) -> dict:
    """Return the search, the tuned and the scenario's own gains' figures on the same starts."""
    if search.search_n > search.n:
        search = replace(search, search_n=search.n)
    found = search_gains(spec, search, runner, progress)
    tuned = verify(spec, search, runner, found['gains'], 'tuned')
    own = verify(spec, search, runner, found['own_gains'], 'own gains')
    return {'spec': {'controller': spec.controller, 'scenario': spec.scenario,
                     'settle_within_s': spec.settle_within, 'fraction': spec.fraction,
                     'saturation': spec.saturation, 'tv_max': spec.tv_max,
                     'parameters': spec.parameters},
            'search': {'n': search.n, 'search_n': search.search_n, 'seed': search.seed,
                       'generations': found['generations'], 'popsize': search.popsize,
                       'evaluations': found['evaluations'], 'margin_s': search.margin,
                       'search_fraction': found['search_fraction']},
            'duration': search.duration, 'settle_tol': search.settle_tol,
            'omega_max': search.omega_max, 'lift_limit': search.lift_limit,
            'T_c': spec.settle_within,
            'gains': found['gains'], 'own_gains': found['own_gains'],
            'controllers': {f'{spec.controller} tuned': tuned,
                            f'{spec.controller} own gains': own},
            'feasible': missed(spec, tuned) is None, 'missed': missed(spec, tuned)}


def params_document(spec: Spec, gains: dict) -> dict:
    """Return the scenario's params file with the law, its gains and the spec's plant settings."""
    with open(scenario_path(spec.scenario)) as stream:
        document = yaml.safe_load(stream)
    values = {'controller': spec.controller, **spec.run_parameters(gains)}
    for key, value in values.items():
        node = 'plant' if key.startswith('perturbation.') else 'controller'
        block = document.setdefault(node, {}).setdefault('ros__parameters', {})
        *parents, leaf = key.split('.')
        for parent in parents:
            block = block.setdefault(parent, {})
        block[leaf] = value
    return document


def write_params_file(path, result: dict, spec: Spec, command: str) -> None:
    """Write the tuned params file: `pendulum3d run/simulate --scenario` and ros2 read it."""
    tuned = result['controllers'][f'{spec.controller} tuned']
    own = result['controllers'][f'{spec.controller} own gains']
    header = (f'# Tuned by: {command}\n'
              f'# {tuned["fraction_meeting_spec"]:.3f} of {tuned["n"]} seeded starts settle '
              f'within {spec.settle_within:g} s (with the gains of the scenario file: '
              f'{own["fraction_meeting_spec"]:.3f}).\n')
    text = yaml.safe_dump(params_document(spec, result['gains']), sort_keys=False,
                          default_flow_style=None)
    with open(path, 'w') as stream:
        stream.write(header + text)
