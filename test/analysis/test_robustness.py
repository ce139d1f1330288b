"""
`pendulum3d study robustness`: the Monte Carlo under one perturbation's values.

With every perturbation at zero it is `study montecarlo` (same seed, same numbers); a
saturation far above the peak torque is none; a saturation below the gravity torque's maximum
m g |r_cm| = 65.8 N m keeps some starts from the upright within T_c; the noise streams do not
depend on how the batch was split. Short runs and few starts: the file runs in well under a
minute.
"""

import json

from pendulum3d_ros.analysis import robustness, study
from pendulum3d_ros.cli.main import main
import pytest

RUNNER = study.Runner(workers=1, progress=False)
KW = {'n': 4, 'seed': 4, 'duration': 1.0}


def without_wall(row):
    return {k: v for k, v in row.items() if k not in ('wall_time_s', 'value')}


def test_zero_perturbation_is_the_montecarlo_and_a_saturation_far_above_the_peak_is_none():
    mc = study.montecarlo(['gptsmc', 'gsmc'], runner=RUNNER, **KW)['report']
    rb = robustness.robustness(['gptsmc', 'gsmc'], 'saturation', [0.0, 1e6], runner=RUNNER,
                               **KW)
    assert rb['T_c'] == mc['T_c'] and rb['bound_sup_s'] == mc['bound_sup_s']
    assert without_wall(rb['rows'][0]) == without_wall(rb['rows'][1])
    for row in rb['rows']:
        m = mc['controllers'][row['controller']]
        assert row['settling_time_s'] == m['settling_time_s']
        assert row['never'] == m['never_settled']
        assert row['within_tc'] == 1.0 - m['over_tc'] / m['n']
        assert row['max_s'] == m['max_sliding_norm']
        assert row['sliding_lost'] == m['sliding_lost']
        assert row['peak_torque'] == m['peak_torque_norm']
        assert row['tv_after_settle'] == m['torque_tv_after_settle']
        assert row['final_error']['max'] == m['final_attitude_error_max']


def test_a_saturation_below_the_gravity_torque_holds_the_peak_and_slows_the_runs():
    rb = robustness.robustness(['gsmc'], 'saturation', [0.0, 30.0], runner=RUNNER, **KW)
    none, low = rb['rows']
    assert none['peak_torque']['max'] > 60.0
    assert low['peak_torque']['max'] <= 30.0
    assert low['final_error']['median'] > 1.5 * none['final_error']['median']


def test_thresholds_are_the_first_value_below_the_fraction():
    rows = [{'controller': law, 'value': v, 'within_tc': f} for law, v, f in (
        ('gsmc', 0, 1.0), ('gsmc', 1, 0.995), ('gsmc', 2, 0.5), ('gsmc', 3, 1.0),
        ('gptsmc', 0, 1.0), ('gptsmc', 1, 1.0))]
    assert robustness.thresholds({'perturb': 'delay_steps', 'rows': rows}) == {
        'gsmc': 2, 'gptsmc': None}
    for row in rows:
        row['value'] = 10 - row['value']       # saturation: lower is farther from none
    assert robustness.thresholds({'perturb': 'saturation', 'rows': rows}) == {
        'gsmc': 8, 'gptsmc': None}


def test_noise_rows_do_not_depend_on_the_chunks():
    kw = {**KW, 'n': 7}
    whole = robustness.robustness(['gsmc'], 'rate_noise', [0.05], runner=RUNNER, **kw)
    split = robustness.robustness(['gsmc'], 'rate_noise', [0.05],
                                  runner=study.Runner(workers=1, progress=False, chunk_size=3),
                                  **kw)
    assert without_wall(whole['rows'][0]) == without_wall(split['rows'][0])
    clean = robustness.robustness(['gsmc'], 'rate_noise', [0.0], runner=RUNNER, **kw)
    assert without_wall(clean['rows'][0]) != without_wall(whole['rows'][0])


def test_kappa_bound_is_eq_40_for_the_papers_gains():
    bound = robustness.kappa_bound(study.study_scenario('gptsmc'))
    # kappa = |d| + 0.05, J_min = 5.3 kg m^2: rho_max = 4 kappa J_min / (1 + |x1|^2).
    assert bound['rho_max_at_x1_0'] == pytest.approx(4 * 0.2232 * 5.3)
    assert bound['rho_max_at_x1_1'] == pytest.approx(2 * 0.2232 * 5.3)
    assert bound['rho'] == pytest.approx(0.1 * 3 ** 0.5)
    assert 'No bound covers saturation' in bound['text']


def test_robustness_cli_writes_the_issue_shape(tmp_path, capsys):
    path = tmp_path / 'r.json'
    assert main(['study', 'robustness', '--controller', 'all', '--perturb', 'delay_steps',
                 '--values', '0,2', '--n', '3', '--duration', '0.5', '--workers', '1',
                 '--no-progress', '--json', str(path), '--out', str(tmp_path / 'out')]) == 0
    out = capsys.readouterr().out
    assert 'what kappa covers: kappa = 0.2232' in out
    result = json.loads(path.read_text())
    assert result['perturb'] == 'delay_steps'
    assert [(r['controller'], r['value']) for r in result['rows']] == [
        (law, v) for law in ('gptsmc', 'gsmc', 'gfntsmc') for v in (0, 2)]
    for row in result['rows']:
        assert {'controller', 'value', 'n', 'within_tc', 'never', 'settling_time_s',
                'final_error', 'max_s', 'tv_after_settle'} <= set(row)
        assert set(row['final_error']) == {'median', 'max'}
        assert row['n'] == 3
    assert (tmp_path / 'out' / 'robustness-delay_steps.png').stat().st_size > 10000
    assert '| gsmc | 2 | 3 |' in (tmp_path / 'out' / 'robustness-delay_steps.md').read_text()


@pytest.mark.parametrize('argv, match', [
    (['--perturb', 'noise', '--values', '1'],
     "unknown perturbation 'noise'; known: saturation"),
    (['--perturb', 'saturation', '--values', '1,x'], 'must be numbers separated by commas'),
    (['--perturb', 'delay_steps', '--values', '0.5'], 'delay_steps must be whole numbers'),
    (['--perturb', 'attitude_noise', '--values', '5'],
     'perturbation.attitude_noise must lie in [0, 1], got 5.0'),
    (['--perturb', 'saturation', '--values', '-3'],
     'perturbation.saturation must be >= 0, got -3'),
])
def test_bad_robustness_input_is_refused_with_a_reason(argv, match, capsys):
    assert main(['study', 'robustness'] + argv + ['--n', '2', '--duration', '0.01',
                                                  '--workers', '1', '--no-progress']) == 2
    err = capsys.readouterr().err
    assert match in err, err
