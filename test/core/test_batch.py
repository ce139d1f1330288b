"""
The batch engine against the scalar core, its reference: what equal means, on every CPU.

The engine does the scalar core's arithmetic in the same order on numpy arrays; +, -, *, / and
sqrt round alike everywhere, but numpy's exp and power need not be the C library's (with
AVX-512, numpy's X86_V4 dispatch, about one result in twenty differs from CPython's `math` by
one unit in the last place, ulp). A law that is Lipschitz along the run keeps that a last-bit
difference; one that is not amplifies it. The claim, for full runs of the three laws with both
integrators, the tracking command, the exact law, the printed variant and a 180 degree
crossing, with about ten times the margin measured here and on a model of exp and pow a couple
of ulp off the C library's (below): every component of p, w, x1, x2, s and u equals the scalar
core's to a fraction of the series' scale, max(1, peak |value| in the scalar run), that depends
on the law's regime at the step:

- Lipschitz: GSMC; GPTSMC with delta > 0; the exact GPTSMC (delta = 0) until the scalar run's
  |x1| first falls below the settling tolerance 1e-3. Every series to 1e-10.
- GFNTSMC, every step: |xi'|^(2 - gamma2) has an infinite slope at xi' = 0, and the law starts
  there (xi(t0) = xi'(t0) = 0) and holds it there. p, x1, s to 1e-9; w, x2 1e-6; u 1e-3.
- The exact GPTSMC once converged (|x1| < 1e-3): g_p1's slope grows like |x1|^-p1 and the runs
  chatter apart within the converged band. p, x1 to 2e-6; w, x2 1e-2; s 2e-3; u within its
  peak (1, five times the worst measured).

The per-run metrics: crossings and reanchors equal; the settling time within one step; |x1|
at T_c and at the end, max |s|, peak |u| and the overshoot within what those bounds allow at
the steps that set them; the torque's total variation after settling within a factor
1 + 1e-9 where every step after settling is Lipschitz, 1 + 5e-2 for the GFNTSMC, 2 for the
converged exact law (a chattering statistic, measured up to 1.26). And the batch's metrics
are those `core.summary` computes from the batch's own series, exactly.

Worst cases behind the bounds (fraction of the scale; on this AVX-512 Xeon with numpy 2.4.6,
then over 60 runs per case of a model of other CPUs, every result of the engine's exp and pow
moved by a random -2..2 or -1..1 ulp): Lipschitz 3.0e-13 / 2.4e-12; GFNTSMC p 4.3e-12 /
1.7e-11, w 1.1e-8 / 7.1e-8, s 1.9e-12 / 1.3e-11, u 3.5e-6 / 1.7e-5; converged exact law p
8.5e-8 / 2.1e-7, w 3.2e-4 / 7.5e-4, s 8.0e-5 / 1.6e-4, u 7.6e-2 / 0.18; torque variation 4.1e-4
/ 1.6e-3 (GFNTSMC), 2.5e-3 / 0.26 (exact law). A gain off by 1e-6 relative fails them: T_c, p1
and kappa of the GPTSMC, exact or not, c and kappa of the GSMC, lam of the GFNTSMC. The
GFNTSMC's k1, k2 and kappa act on xi alone, which the law holds at zero: off by 1e-6 they move
the run about as much as other CPUs' last bits may (k2 and kappa fail from 1e-4 on; k1, even
off by 1e-2, moves p by 2e-10).

One evaluation of a law on a batch, against the same law on each row: within LAW_ULPS units in
the last place of the row's scale, max(1, peak |value|), per component (measured: 3; 0 with
every dispatched feature disabled on the AMD EPYC here, 1 on another machine). Bit equality is
no claim: it depends on how numpy's exp and power round on the CPU at hand.
test/system/test_cpu_dispatch.py re-runs these cross-checks in subprocesses under numpy's
default dispatch, with each feature it dispatches to on this CPU disabled in turn, and with all
of them disabled.
"""

from dataclasses import dataclass, replace
import math
import os
import pickle
from typing import Dict, Tuple

from helpers.runs import summarize_series
import numpy as np
from pendulum3d_ros.core import attitude, batch, vec3
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.controllers import apply_delta, ControllerKind
from pendulum3d_ros.core.error_dynamics import Command, df1_dx1, error_state, ErrorState, lift_mrp
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.plant import angular_acceleration
from pendulum3d_ros.core.simulation import simulate
import pytest
from scipy.spatial.transform import Rotation

SERIES = ('p', 'w', 'x1', 'x2', 's', 'u')
SETTLE_TOL = 1e-3
LIPSCHITZ, TERMINAL, CONVERGED = 'Lipschitz', 'GFNTSMC', 'exact law, converged'
# Each bound is a fraction of the series' scale (module docstring), about ten times the worst
# difference measured there.
BOUNDS = {
    LIPSCHITZ: dict.fromkeys(SERIES, 1e-10),
    TERMINAL: {'p': 1e-9, 'x1': 1e-9, 's': 1e-9, 'w': 1e-6, 'x2': 1e-6, 'u': 1e-3},
    CONVERGED: {'p': 2e-6, 'x1': 2e-6, 'w': 1e-2, 'x2': 1e-2, 's': 2e-3, 'u': 1.0},
}
# The torque's total variation after settling: batch / scalar within a factor 1 + this.
TV_FACTOR = {LIPSCHITZ: 1e-9, TERMINAL: 5e-2, CONVERGED: 1.0}
METRICS = ('settling_time_s', 'attitude_error_at_tc', 'final_attitude_error',
           'max_sliding_norm', 'peak_torque_norm', 'overshoot_pct', 'torque_tv_after_settle')

# A law on a batch against the same law on each row: ulps of the row's scale (docstring).
LAW_ULPS = 16
# The re-runs of CROSS_CHECKS under other CPU dispatch (test/system/test_cpu_dispatch.py) reuse
# the scalar references of the process that starts them (the scalar core does not use numpy, so
# they do not depend on numpy's dispatch).
REFERENCES_ENV = 'PENDULUM3D_BATCH_REFERENCES'
CROSS_CHECKS = ('the_scalar_core', 'bit_for_bit', 'equal_the_scalar_functions')
LAWS = ('gptsmc', 'gsmc', 'gfntsmc')
INTEGRATORS = ('euler', 'rk4')


def initial_conditions(scenario, n, seed, omega_max=1.0):
    """Return (p0, w0): the scenario's own start first, then uniform random attitudes/rates."""
    p0 = Rotation.random(n, random_state=seed).as_mrp()
    w0 = np.random.default_rng(seed).uniform(-omega_max, omega_max, (n, 3))
    p0[0], w0[0] = scenario.initial_state
    return p0, w0


@dataclass
class Reference:
    """What the cross-check takes from a scalar run: its series as arrays, its summary."""

    series: Dict[str, np.ndarray]
    summary: dict
    crossings: int
    reanchors: int


scalar_references: Dict[tuple, Reference] = {}
if os.environ.get(REFERENCES_ENV):
    with open(os.environ[REFERENCES_ENV], 'rb') as stream:
        scalar_references.update(pickle.load(stream))


def scalar_run(scenario, row_p: Tuple[float, ...], row_w: Tuple[float, ...],
               lift_limit) -> Reference:
    """Return the scalar core's run from one start (each computed once per process)."""
    key = (scenario, row_p, row_w, lift_limit)
    if key not in scalar_references:
        run = simulate(replace(scenario, initial_state=(row_p, row_w)), lift_limit=lift_limit)
        scalar_references[key] = Reference({name: np.array(getattr(run.series, name))
                                            for name in SERIES + ('t',)},
                                           run.summary, run.crossings, run.reanchors)
    return scalar_references[key]


def regimes(scenario, x1_norm: np.ndarray) -> np.ndarray:
    """Return the law's regime at each step of a run whose |x1| is `x1_norm` (docstring)."""
    law = scenario.controller
    if law.kind is ControllerKind.GFNTSMC:
        return np.full(len(x1_norm), TERMINAL, dtype=object)
    regime = np.full(len(x1_norm), LIPSCHITZ, dtype=object)
    if law.kind is ControllerKind.GPTSMC and law.gptsmc.delta == 0.0:
        small = np.flatnonzero(x1_norm < SETTLE_TOL)
        if len(small):
            regime[small[0]:] = CONVERGED
    return regime


def check_series(name: str, got: np.ndarray, expected: np.ndarray, regime: np.ndarray,
                 run: int) -> np.ndarray:
    """
    Check every component of a series against its bound; return the bound on |difference|.

    The bound per step is on each component; the returned one, sqrt(3) times as large, is on
    the norm of the difference, what the metrics (norms) may differ by.
    """
    scale = max(1.0, float(np.abs(expected).max()))
    bound = np.array([BOUNDS[r][name] for r in regime]) * scale
    difference = np.abs(got - expected).max(axis=1)
    over = np.flatnonzero(difference > bound)
    if len(over):
        k = int(over[0])
        pytest.fail(f'{name} of run {run} differs from the scalar core by {difference[k]:.3g} '
                    f'at step {k} ({regime[k]}: bound {BOUNDS[regime[k]][name]:g} x scale '
                    f'{scale:.3g}); {len(over)} of {len(bound)} steps over')
    return math.sqrt(3.0) * bound


def same_metric(got, expected) -> bool:
    """Return whether a batch metric (NaN: undefined) is the summary's (None: undefined)."""
    if expected is None:
        return bool(np.isnan(got))
    return bool(got == expected)


def check_metrics(scenario, result, i: int, ref: Reference, regime: np.ndarray,
                  bound: Dict[str, np.ndarray]) -> None:
    """Check run i's metrics against its own series and against the scalar core's."""
    got = {key: result.metrics[key][i] for key in METRICS}
    assert result.metrics['crossings'][i] == ref.crossings
    assert result.metrics['reanchors'][i] == ref.reanchors
    own = summarize_series(result.series['t'].tolist(), result.series['x1'][:, i].tolist(),
                           result.series['s'][:, i].tolist(), result.series['u'][:, i].tolist(),
                           scenario.controller.gptsmc.T_c, SETTLE_TOL)
    for key in METRICS:
        assert same_metric(got[key], own[key]), f'{key} of run {i}: {got[key]} != {own[key]}'
    expected = ref.summary
    if expected['settling_time_s'] is None:
        assert np.isnan(got['settling_time_s'])
    else:
        steps_apart = abs(got['settling_time_s'] - expected['settling_time_s']) / scenario.dt
        assert round(steps_apart) <= 1, f'settling time of run {i}: {steps_apart:.0f} steps off'
    k_tc = int(np.searchsorted(ref.series['t'], scenario.controller.gptsmc.T_c - 1e-12))
    checks = [('attitude_error_at_tc', bound['x1'][min(k_tc, len(regime) - 1)]),
              ('final_attitude_error', bound['x1'][-1])]
    for key, name in (('max_sliding_norm', 's'), ('peak_torque_norm', 'u')):
        # |max_k |a_k| - max_k |b_k|| <= the difference at the step of either maximum.
        at = [int(np.argmax(np.linalg.norm(series, axis=1)))
              for series in (result.series[name][:, i], ref.series[name])]
        checks.append((key, max(bound[name][k] for k in at)))
    # overshoot = 100 E / I (E an excursion of a component of x1, I its initial magnitude):
    # off by at most (100 + overshoot) b / I where x1 is off by b.
    initial = np.abs(ref.series['x1'][0])
    counted = initial[initial >= 1e-6]
    if len(counted):
        checks.append(('overshoot_pct', (100.0 + expected['overshoot_pct'])
                       * float(bound['x1'].max()) / float(counted.min())))
    for key, allowed in checks:
        if expected[key] is None:
            assert np.isnan(got[key]), f'{key} of run {i}: {got[key]!r}, the scalar core none'
            continue
        assert abs(got[key] - expected[key]) <= allowed, (
            f'{key} of run {i}: {got[key]!r} against {expected[key]!r}, more than {allowed:.3g}')
    tv, tv_expected = got['torque_tv_after_settle'], expected['torque_tv_after_settle']
    if tv_expected is None:
        assert np.isnan(tv)
    else:
        settled = int(round(expected['settling_time_s'] / scenario.dt))
        factor = max(TV_FACTOR[r] for r in set(regime[settled:]))
        assert tv_expected > 0.0 and abs(math.log(tv / tv_expected)) <= math.log1p(factor), (
            f'torque TV of run {i}: {tv!r} against {tv_expected!r}, beyond 1 + {factor:g} times')


def assert_matches_scalar(scenario, p0, w0, lift_limit=3.0):
    """Run the batch from (p0, w0) and check every run of it against the scalar core's."""
    result = batch.simulate_batch(scenario, p0, w0, record=True, lift_limit=lift_limit)
    for i in range(len(p0)):
        ref = scalar_run(scenario, tuple(p0[i]), tuple(w0[i]), lift_limit)
        regime = regimes(scenario, np.linalg.norm(ref.series['x1'], axis=1))
        bound = {name: check_series(name, result.series[name][:, i], ref.series[name], regime, i)
                 for name in SERIES}
        check_metrics(scenario, result, i, ref, regime, bound)
    return result


@pytest.mark.parametrize('integrator', INTEGRATORS)
@pytest.mark.parametrize('kind', LAWS)
def test_full_runs_match_the_scalar_core(kind, integrator):
    """6 s (past T_c = 4 s, into the converged phase), the paper's start and a random one."""
    scenario = load_scenario('upright', controller=kind, integrator=integrator, duration=6.0)
    p0, w0 = initial_conditions(scenario, 2, seed=5)
    assert_matches_scalar(scenario, p0, w0)


def test_tracking_command_matches_the_scalar_core():
    """A moving command exercises D(p_c), w_c and w_c' (zero on upright)."""
    scenario = load_scenario('tracking', duration=5.0)
    p0, w0 = initial_conditions(scenario, 2, seed=6)
    assert_matches_scalar(scenario, p0, w0)


def test_exact_law_and_printed_variant_match_the_scalar_core():
    scenario = load_scenario('upright', duration=6.0, parameters={'gptsmc.delta': 0.0})
    p0, w0 = initial_conditions(scenario, 2, seed=7)
    assert_matches_scalar(scenario, p0, w0)
    printed = load_scenario('upright', duration=2.0, parameters={'gptsmc.variant': 'printed'})
    assert_matches_scalar(printed, p0, w0)


def test_a_180_degree_crossing_matches_the_scalar_core_with_and_without_the_lift():
    """Row 1 spins through 180 degrees (found by the Monte Carlo at omega_max = 3)."""
    scenario = load_scenario('upright', duration=6.0)
    p0 = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.9]])
    w0 = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
    lifted = assert_matches_scalar(scenario, p0, w0, lift_limit=3.0)
    printed = assert_matches_scalar(scenario, p0, w0, lift_limit=None)
    # Out through 180 degrees and back the same way (the lift unwinds rather than jump).
    assert list(lifted.metrics['crossings']) == [0, 2]
    assert list(lifted.metrics['reanchors']) == [0, 0]
    assert list(printed.metrics['crossings'])[1] >= 1
    # With the lift s never leaves zero; with eq. (10) as printed it jumps at the crossing.
    assert np.abs(lifted.series['s'][:, 1]).max() < 1e-3
    assert np.abs(printed.series['s'][:, 1]).max() > 0.1
    # A tight limit (|x1| peaks at 1.022 here) forces the fall-back to the short set: the law
    # re-anchors for that row only, and still matches the scalar core.
    tight = assert_matches_scalar(replace(scenario, duration=3.0), p0, w0, lift_limit=1.01)
    assert list(tight.metrics['reanchors'])[1] >= 1
    assert np.abs(tight.series['s'][:, 1]).max() < 1e-3


def random_components(rng, n=50, scale=1.0):
    return tuple(rng.normal(size=n) * scale for _ in range(3))


def textbook(scenario):
    """Return D(p), Sigma(p), df1/dx1 and dw/dt composed of vec3's matrix products."""
    def dcm(p):
        px, pp = attitude.skew(p), vec3.dot(p, p)
        k = 1.0 / ((1.0 + pp) * (1.0 + pp))
        return vec3.mat_add(vec3.IDENTITY,
                            vec3.mat_add(vec3.mat_scale(8.0 * k, vec3.matmul(px, px)),
                                         vec3.mat_scale(-4.0 * (1.0 - pp) * k, px)))

    def sigma(p):
        return vec3.mat_add(vec3.mat_add(vec3.mat_scale(1.0 - vec3.dot(p, p), vec3.IDENTITY),
                                         vec3.mat_scale(2.0, attitude.skew(p))),
                            vec3.mat_scale(2.0, vec3.outer(p, p)))

    def d_f1(x1, x2):
        m = vec3.mat_add(
            vec3.mat_add(vec3.mat_scale(-2.0, vec3.outer(x2, x1)),
                         vec3.mat_scale(-2.0, attitude.skew(x2))),
            vec3.mat_add(vec3.mat_scale(2.0 * vec3.dot(x1, x2), vec3.IDENTITY),
                         vec3.mat_scale(2.0, vec3.outer(x1, x2))))
        return vec3.mat_scale(0.25, m)

    def w_dot(p, w, torque):
        params = scenario.plant
        d = dcm(p)
        gravity = vec3.scale(-params.mass * params.gravity,
                             vec3.cross(params.r_cm, (d[0][2], d[1][2], d[2][2])))
        total = vec3.add(vec3.sub(gravity, vec3.cross(w, vec3.matvec(params.inertia, w))), torque)
        return vec3.matvec(params.inertia_inv, total)

    return dcm, sigma, d_f1, w_dot


def test_the_written_out_forms_equal_the_textbook_products_bit_for_bit():
    """The core's D(p), Sigma(p), df1/dx1, J w skip products by zeros; nothing else moves."""
    rng = np.random.default_rng(3)
    scenario = load_scenario('upright')
    dcm, sigma, d_f1, w_dot = textbook(scenario)
    for scale in (1e-9, 0.1, 1.0, 3.0):
        p, w, u = (random_components(rng, scale=scale) for _ in range(3))
        np.testing.assert_array_equal(attitude.mrp_to_dcm(p), dcm(p))
        np.testing.assert_array_equal(attitude.up_in_body(p), np.array(dcm(p))[:, 2])
        np.testing.assert_array_equal(attitude.sigma(p), sigma(p))
        np.testing.assert_array_equal(attitude.sigma_inverse(p),
                                      vec3.mat_scale(1.0 / (1.0 + vec3.dot(p, p)) ** 2,
                                                     vec3.transpose(sigma(p))))
        np.testing.assert_array_equal(df1_dx1(p, w), d_f1(p, w))
        np.testing.assert_array_equal(angular_acceleration(p, w, u, scenario.plant),
                                      w_dot(p, w, u))
        for i in (0, 1):                # the same functions on floats
            row = [tuple(float(c[i]) for c in v) for v in (p, w, u)]
            assert attitude.mrp_to_dcm(row[0]) == dcm(row[0])
            assert attitude.sigma(row[0]) == sigma(row[0])
            assert df1_dx1(row[0], row[1]) == d_f1(row[0], row[1])
            assert angular_acceleration(*row, scenario.plant) == w_dot(*row)


def test_shepperd_route_and_lift_equal_the_scalar_functions():
    rng = np.random.default_rng(4)
    rotations = Rotation.random(200, random_state=4)
    # Half of them within a few degrees of 180 (the quaternion route of eq. 10).
    axes = rng.normal(size=(100, 3))
    near_pi = Rotation.from_rotvec(axes / np.linalg.norm(axes, axis=1)[:, None]
                                   * rng.uniform(np.pi - 0.2, np.pi, (100, 1)))
    p = np.vstack([rotations.as_mrp(), near_pi.as_mrp()])
    comps = batch.to_components(p)
    d = attitude.mrp_to_dcm(comps)
    got = batch.from_components(attitude.dcm_to_mrp(d, batch.ArrayMath))
    rows = [tuple(tuple(float(d[r][c][i]) for c in range(3)) for r in range(3))
            for i in range(len(p))]
    np.testing.assert_array_equal(got, [attitude.dcm_to_mrp(row) for row in rows])
    previous = batch.to_components(-p * rng.uniform(0.5, 1.5, (len(p), 1)))
    for limit in (None, 1.5, 3.0):
        x1, crossed, reanchor = lift_mrp(comps, previous, limit, batch.ArrayMath)
        reanchor = np.broadcast_to(reanchor, crossed.shape)      # False: no row re-anchors
        for i in range(len(p)):
            ref = lift_mrp(tuple(p[i]), tuple(c[i] for c in previous), limit)
            assert tuple(c[i] for c in x1) == ref[0]
            assert (crossed[i], reanchor[i]) == ref[1:]


def stacked(states):
    """Return the ErrorStates of single rows as one batch ErrorState (components of N)."""
    def stack(values):
        if isinstance(values[0][0], tuple):
            return tuple(stack([v[i] for v in values]) for i in range(3))
        return tuple(np.array([v[i] for v in values]) for i in range(3))
    return ErrorState(**{name: stack([getattr(e, name) for e in states])
                         for name in ('x1', 'x2', 'f1', 'f2', 'sigma', 'df1_dx1')})


@pytest.mark.parametrize('kind, parameters', [
    ('gptsmc', {}), ('gptsmc', {'gptsmc.delta': 0.0}), ('gptsmc', {'gptsmc.variant': 'printed'}),
    ('gsmc', {}), ('gfntsmc', {})])
def test_the_laws_on_a_batch_equal_the_scalar_functions(kind, parameters):
    """
    One law object on arrays, rows anchored at different times, against the same on each row.

    Rows 0 and 1 sit on x1 = 0 (g_p1's rho = 0 for the exact law) and x1' = 0 (GFNTSMC's
    |xi'|^(2 - gamma2) at its infinite slope); half the rows are re-anchored later, so tau,
    and P(tau) on either side of T, differ between rows. Equal to LAW_ULPS ulp of the row's
    scale, whatever numpy's exp and power dispatch to.
    """
    scenario = load_scenario('upright', controller=kind, parameters=parameters)
    rng = np.random.default_rng(8)
    n = 40
    p = Rotation.random(n, random_state=8).as_mrp()
    w = rng.normal(size=(n, 3))
    p[0], w[0] = 0.0, 0.0
    p[1], w[1] = (0.1, -0.2, 0.3), 0.0
    command = Command(p=(0.05, 0.0, -0.1), w=(0.2, 0.1, 0.0), w_dot=(0.0, 0.3, 0.1))
    rows = [error_state(tuple(p[i]), tuple(w[i]), command, scenario.plant) for i in range(n)]
    later = [error_state(tuple(p[i]), tuple(0.5 * w[i]), command, scenario.plant)
             for i in range(n)]
    mask = np.arange(n) % 2 == 1
    t_a, t_b, t = 0.0, 0.5 + 0.3 * rng.random(), 1.0    # T = 0.8: t - t_a past it, t - t_b in
    law = scenario.controller.make_law(batch.ArrayMath)
    law.anchor(t_a, stacked(rows))
    batch.anchor_rows(law, t_b, stacked(later), mask)
    v, s = law.control(t, stacked(rows))
    u = apply_delta(stacked(rows), scenario.plant, v)
    for i in range(n):
        scalar = scenario.controller.make_law()
        scalar.anchor(t_a, rows[i])
        if mask[i]:
            scalar.anchor(t_b, later[i])
        v_i, s_i = scalar.control(t, rows[i])
        u_i = scalar.output(t, rows[i], scenario.plant).u
        for name, got, expected in (('v', v, v_i), ('s', s, s_i), ('u', u, u_i)):
            got = tuple(float(c[i]) for c in got)
            np.testing.assert_allclose(got, expected, rtol=0.0, err_msg=f'{name}, row {i}',
                                       atol=LAW_ULPS * math.ulp(max(1.0, *map(abs, expected))))


@pytest.mark.parametrize('p0, w0, match', [
    (np.zeros((2, 2)), np.zeros((2, 3)), r'p0 must be an array of shape \(N, 3\)'),
    (np.zeros((2, 3)), np.zeros((3, 3)), 'p0 and w0 must have the same shape'),
    (np.zeros((2, 3)), np.full((2, 3), np.nan), 'w0 must be finite'),
])
def test_bad_initial_conditions_refused(p0, w0, match):
    with pytest.raises(ParameterError, match=match):
        batch.simulate_batch(load_scenario('upright', duration=0.01), p0, w0)
