"""The streaming run summary against hand-built series with known answers."""

import math

from helpers.runs import METRIC_KEYS, summarize_series, SUMMARY_KEYS
from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.run_report import AnswerReport, Description
from pendulum3d_ros.core.summary import (AnswerSummary, explain_unjoined, format_laws,
                                         LatencyHistogram, law_list, RunSummary,
                                         StampJoin, summary_of, UNJOINED_WHY)
import pytest

ZERO = (0.0, 0.0, 0.0)


def series(x1, u=None, s=None, dt=0.5):
    n = len(x1)
    return ([k * dt for k in range(n)], x1, s or [ZERO] * n, u or [ZERO] * n)


def test_keys_in_simulate_json_order():
    assert list(summarize_series(*series([(1.0, 0.0, 0.0)]), T_c=1.0)) == list(METRIC_KEYS)


def test_settling_time_is_the_sample_after_the_last_one_above():
    # |x1|: 1, 0.5, 1e-4, 0.01 (above again), 1e-4, 1e-5  ->  settled from t = 2.0
    x1 = [(1.0, 0, 0), (0.5, 0, 0), (1e-4, 0, 0), (0, 0.01, 0), (0, 0, 1e-4), (1e-5, 0, 0)]
    m = summarize_series(*series(x1), T_c=1.0, settle_tol=1e-3)
    assert m['settling_time_s'] == 2.0
    assert m['final_attitude_error'] == 1e-5
    assert m['attitude_error_at_tc'] == 1e-4         # t = 1.0 is the first at or after T_c


def test_never_settled_below_from_the_start_and_tc_after_the_end():
    assert summarize_series(*series([(0.1, 0, 0)] * 3), T_c=1.0)['settling_time_s'] is None
    m = summarize_series(*series([(1e-5, 0, 0)] * 3), T_c=10.0)
    assert m['settling_time_s'] == 0.0
    assert m['attitude_error_at_tc'] is None
    assert m['torque_tv_after_settle'] == 0.0


def test_exactly_the_tolerance_counts_as_above():
    m = summarize_series(*series([(1e-3, 0, 0), (1e-3, 0, 0), (0, 0, 0)]), T_c=0.0)
    assert m['settling_time_s'] == 1.0


def test_peaks_are_norms():
    s = [(3.0, 4.0, 0.0), (0.0, 0.0, -1.0)]
    u = [(1.0, 2.0, 2.0), (0.0, -6.0, 8.0)]
    m = summarize_series(*series([(1, 0, 0), (1, 0, 0)], u=u, s=s), T_c=0.0)
    assert m['max_sliding_norm'] == 5.0
    assert m['peak_torque_norm'] == 10.0


def test_overshoot_against_each_initial_sign():
    # x1 = (0.2, -0.5, 1e-7): axis 1 dips to -0.05 (25 %), axis 2 reaches +0.05 (10 %),
    # axis 3 starts below 1e-6 and is left out although it swings by 1e-3.
    x1 = [(0.2, -0.5, 1e-7), (-0.05, 0.0, -1e-3), (0.0, 0.05, 1e-3), (0.0, 0.0, 0.0)]
    assert summarize_series(*series(x1), T_c=0.0)['overshoot_pct'] == pytest.approx(25.0)
    monotone = [(0.2, -0.5, 0.0), (0.1, -0.2, 0.0), (0.0, 0.0, 0.0)]
    assert summarize_series(*series(monotone), T_c=0.0)['overshoot_pct'] == 0.0


def test_torque_total_variation_counts_only_after_settling():
    # settled from t = 1.0 (sample 2); the torque jumps by 3-4-5 = 5 N m twice after it and
    # by 100 N m before it; the time after settling is 3 * 0.5 = 1.5 s.
    x1 = [(1.0, 0, 0), (1.0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0), (0, 0, 0)]
    u = [(100.0, 0, 0), (0, 0, 0), (0, 0, 0), (3.0, 4.0, 0), (0, 0, 0), (0, 0, 0)]
    m = summarize_series(*series(x1, u=u), T_c=0.0)
    assert m['settling_time_s'] == 1.0
    assert m['torque_tv_after_settle'] == pytest.approx(10.0 / 1.5)


def test_no_total_variation_when_settled_at_the_last_sample_or_never():
    x1 = [(1.0, 0, 0), (0, 0, 0)]
    assert summarize_series(*series(x1), T_c=0.0)['torque_tv_after_settle'] is None
    assert summarize_series(*series([(1.0, 0, 0)] * 2), T_c=0.0)['torque_tv_after_settle'] is None


def test_no_sample_is_an_error():
    with pytest.raises(ValueError, match='no control step'):
        RunSummary(T_c=1.0).metrics()


def test_constant_memory():
    summary = RunSummary(T_c=1.0)
    before = len(vars(summary))
    for k in range(10000):
        summary.add(k * 1e-3, (math.sin(k), 0.0, 0.0), ZERO, (k, 0.0, 0.0))
    assert len(vars(summary)) == before
    assert summary.steps == 10000


def test_join_pairs_topics_by_stamp_in_any_interleaving():
    direct, joined = RunSummary(T_c=0.002), RunSummary(T_c=0.002)
    samples = {ns: ((ns * 1e-9, 0, 0), (0, ns * 1e-9, 0), (0, 0, ns)) for ns in
               range(0, 5_000_000, 1_000_000)}
    for ns, (x1, s, u) in samples.items():
        direct.add(ns * 1e-9, x1, s, u)
    join = StampJoin(joined)
    stamps = sorted(samples)
    # u runs two steps ahead of x1, s one step behind x1: each topic in order on its own.
    order = [('u', stamps[0]), ('u', stamps[1]), ('x1', stamps[0]), ('u', stamps[2]),
             ('x1', stamps[1]), ('s', stamps[0]), ('u', stamps[3]), ('x1', stamps[2]),
             ('s', stamps[1]), ('u', stamps[4]), ('x1', stamps[3]), ('s', stamps[2]),
             ('x1', stamps[4]), ('s', stamps[3]), ('s', stamps[4])]
    index = {'x1': 0, 's': 1, 'u': 2}
    for part, ns in order:
        join.add(part, ns, samples[ns][index[part]])
    join.add('u', stamps[4], (0, 0, 0))              # a re-sent torque of a counted step
    assert joined.metrics() == direct.metrics()
    assert joined.steps == 5 and join.dropped == 0


def test_join_drops_a_step_that_lost_a_sample():
    summary = RunSummary(T_c=0.0)
    join = StampJoin(summary)
    join.add('x1', 0, (1.0, 0, 0))
    join.add('u', 0, ZERO)                           # its s never comes
    for part in ('x1', 's', 'u'):
        join.add(part, 1, (0.5, 0, 0))
    assert summary.steps == 1 and join.dropped == 1
    assert summary.metrics()['final_attitude_error'] == 0.5


def test_join_far_behind_drops_exactly_the_incomplete_steps():
    """With u 3000 steps ahead of x1 and s and every 7th s lost: the direct summary."""
    direct, joined = RunSummary(T_c=0.002), RunSummary(T_c=0.002)
    join = StampJoin(joined)
    steps, lead = 10_000, 3000
    value = {ns: (ns * 1e-9, 1e-3, 0.0) for ns in range(steps)}
    for ns in range(steps):
        if ns % 7:
            direct.add(ns * 1e-9, value[ns], value[ns], value[ns])
    for k in range(steps + lead):
        if k < steps:
            join.add('u', k, value[k])
        if k >= lead:
            ns = k - lead
            join.add('x1', ns, value[ns])
            if ns % 7:
                join.add('s', ns, value[ns])
    assert join.dropped == len(range(0, steps, 7))
    assert joined.metrics() == direct.metrics() and joined.steps == direct.steps


def test_unjoined_steps_are_counted_by_what_they_lack():
    summary = RunSummary(T_c=0.0)
    join = StampJoin(summary)
    join.add('u', 0, ZERO)                           # a torque without x1 and s
    join.add('x1', 1, ZERO)
    join.add('u', 1, ZERO)                           # its s never comes
    join.add('s', 2, ZERO)                           # s only
    for ns in (3, 4):
        for part in ('x1', 's', 'u'):
            join.add(part, ns, ZERO)
    join.add('x1', 5, ZERO)                          # the run ends with 5 and 6 half in
    join.add('u', 6, ZERO)
    unjoined = join.unjoined(plant_states=10)
    # 10 states: 2 joined, 3 dropped, 2 in flight, 3 (7, 8, 9) no part came for.
    assert summary.steps == 2 and join.dropped == 3 and join.seen() == 7
    assert unjoined['plant_steps'] == 10
    assert unjoined['reasons'] == {'no answer': 3, 'no s': 1, 'no x1, torque': 1,
                                   'no x1, s': 1, 'in flight': 2}
    assert sum(unjoined['reasons'].values()) == 10 - summary.steps
    assert unjoined['why']['no answer'] == UNJOINED_WHY['no answer']
    assert unjoined['why']['no s'] == UNJOINED_WHY['lost']
    assert join.unjoined()['reasons'] == {'no s': 1, 'no x1, s': 1, 'no x1, torque': 1,
                                          'in flight': 2}


def test_states_the_controller_never_answered_are_no_answer():
    """Real time: the controller answers the newest state, so whole stamps never come."""
    summary = RunSummary(T_c=0.0)
    join = StampJoin(summary)
    answered = [k for k in range(3000) if k % 3 == 0 or k % 7 == 0]
    for k in answered:
        for part in ('u', 'x1', 's'):
            join.add(part, k, ZERO)
    unjoined = join.unjoined(plant_states=3000)
    assert unjoined['reasons'] == {'no answer': 3000 - len(answered)}
    assert summary.steps == len(answered)
    lines = explain_unjoined(unjoined, summary.steps)
    assert lines[0] == f'{3000 - len(answered)} of 3000 plant states not in the ' \
        f'{len(answered)} steps:'
    assert lines[1].startswith(f'{3000 - len(answered)} no answer: the controller answered')
    # Nothing to explain: no lines.
    full = StampJoin(RunSummary(T_c=0.0))
    for part in ('u', 'x1', 's'):
        full.add(part, 0, ZERO)
    assert explain_unjoined(full.unjoined(plant_states=1), 1) == []


def test_laws_say_which_ran_from_when():
    laws = law_list([(0, 'gptsmc'), (731_000_000, 'gsmc'), (900_000_000, 'gsmc'),
                     (None, 'gfntsmc')])
    assert laws == [{'controller': 'gptsmc', 'from_s': 0.0},
                    {'controller': 'gsmc', 'from_s': 0.731},
                    {'controller': 'gfntsmc', 'from_s': None}]
    assert format_laws(laws) == 'gptsmc from 0 s, gsmc from 0.731 s, gfntsmc from ?'
    summary = RunSummary(T_c=0.0)
    summary.add(0.0, ZERO, ZERO, ZERO)
    described = summary.summary(Description('upright', 'gsmc', 'euler', 0.001, 1.0), 1.0).json()
    assert list(described) == list(SUMMARY_KEYS)
    assert described['laws'] == [{'controller': 'gsmc', 'from_s': 0.0}]
    assert described['unjoined'] == {'plant_steps': None, 'reasons': {}, 'why': {}}


def test_latency_percentiles_to_one_bin():
    histogram = LatencyHistogram(bin_s=1e-4, limit_s=0.1)
    for k in range(1, 1001):                         # 0.01 ms ... 10 ms in steps of 0.01 ms
        histogram.add(k * 1e-5)
    assert histogram.total == 1000
    # The true median is 5.00 ms, the true p99 9.90 ms: each reported at most one bin above.
    assert 5.0e-3 <= histogram.percentile(0.5) <= 5.0e-3 + 1e-4 + 1e-12
    assert 9.9e-3 <= histogram.percentile(0.99) <= 9.9e-3 + 1e-4 + 1e-12
    histogram.add(5.0)                               # beyond the last bin
    histogram.add(math.inf)                          # a torque that never came
    assert histogram.percentile(1.0) == math.inf
    assert LatencyHistogram().percentile(0.5) is None


def test_total_variation_from_its_own_settling_time():
    t = [0.0, 0.1, 0.2, 0.3, 0.4]
    x1 = [(1.0, 0, 0), (0.5, 0, 0), (1e-4, 0, 0), (1e-5, 0, 0), (0.0, 0, 0)]
    u = [(9, 9, 9), (0, 0, 0), (0, 0, 2), (0, 0, 0), (0, 0, 0)]
    metrics = summarize_series(t, x1, [(0, 0, 0)] * 5, u, T_c=4.0, settle_tol=1e-3)
    assert metrics['settling_time_s'] == 0.2
    assert metrics['torque_tv_after_settle'] == pytest.approx(2.0 / 0.2)


def test_the_controllers_summary_travels_as_json_and_completes_to_the_same_summary():
    # Ground truth: a RunSummary fed the steps directly. The controller's copy sees a re-sent
    # answer and an older one too (both not counted again), and its report goes through JSON.
    x1 = [(1.0, 0.2, 0), (0.5, 0, 0.1), (1e-4, 0, 0), (0, 1e-5, 0)]
    u = [(3.0, 0, 0), (1.0, 2.0, 0), (0, 0, 0.5), (0.1, 0, 0)]
    s = [(0.3, 0, 0), (0, 0.1, 0), (0, 0, 0), (1e-3, 0, 0)]
    direct = RunSummary(T_c=1.0)
    walls = iter([10.0, 10.5, 11.0, 12.25])
    answered = AnswerSummary(RunSummary(T_c=1.0), clock=lambda: next(walls))
    assert answered.report() is None
    order = [0, 1, 1, 0, 2, 3]
    for k in order:
        answered.add(k * 500_000_000, x1[k], s[k], u[k])
    for k in range(4):
        direct.add(k * 0.5, x1[k], s[k], u[k])
    sent = jsonfile.loads(jsonfile.compact(answered.report()))
    assert sent['newest_ns'] == 1_500_000_000 and sent['wall_time_s'] == 2.25
    assert sent['steps'] == 4 and sent['max_sliding_norm'] == 0.3        # flat, as it was
    report = jsonfile.record_of(AnswerReport, sent, 'the summary sent')
    assert report == answered.report()
    described = Description('a', 'gsmc', 'euler', 0.5, 2.0)
    assert summary_of(report.figures, described, 2.25) == direct.summary(described, 2.25)
