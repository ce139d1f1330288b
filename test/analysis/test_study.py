"""
The study commands, their parallel backends, the two defects and their fixes.

Initial conditions, summaries, the design's bound, the process pool and a Dask LocalCluster
on 127.0.0.1, the chattering and 180 degree fixes, the command line.

Kept small (short runs, few trajectories) so that the whole file runs in well under a minute.
"""

import json
import math

import numpy as np
from pendulum3d_ros.analysis import study
from pendulum3d_ros.cli.main import main
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.simulation import simulate
import pytest
from scipy.spatial.transform import Rotation

MC_KEYS = {'n', 'settling_time_s', 'over_tc', 'never_settled', 'peak_torque_norm',
           'shadow_switches', 'wall_time_s', 'trajectory_steps_per_s'}


def test_initial_conditions_are_uniform_seeded_and_bounded():
    p0, w0 = study.initial_conditions(4000, seed=12, omega_max=2.0)
    assert p0.shape == w0.shape == (4000, 3)
    assert np.all(np.linalg.norm(p0, axis=1) <= 1.0 + 1e-12)       # short MRPs
    assert np.all(np.abs(w0) <= 2.0) and np.abs(w0).max() > 1.9
    # Uniform on SO(3): the quaternion's scalar part w has E[w^2] = 1/4, E[|w|] = 4 / (3 pi).
    w = np.abs(Rotation.from_mrp(p0).as_quat()[:, 3])
    assert np.mean(w ** 2) == pytest.approx(0.25, abs=0.01)
    assert np.mean(w) == pytest.approx(4 / (3 * math.pi), abs=0.01)
    again = study.initial_conditions(4000, seed=12, omega_max=2.0)
    np.testing.assert_array_equal(again[0], p0)
    assert not np.array_equal(study.initial_conditions(10, seed=13)[0], p0[:10])


def test_settling_summary_counts_never_as_infinite():
    settling = np.array([1.0, 2.0, 3.0, np.nan])
    summary = study.settling_summary(settling)
    assert summary['median'] == 3.0 and summary['max'] is None
    outcome = {'metrics': {'settling_time_s': np.array([1.0, 4.5, np.nan, 3.9]),
                           'peak_torque_norm': np.array([1.0, 2.0, 3.0, 4.0]),
                           'crossings': np.array([0, 2, 0, 0]),
                           'reanchors': np.array([0, 0, 0, 0]),
                           'max_sliding_norm': np.array([1e-5, 0.5, 1e-5, 1e-5]),
                           'final_attitude_error': np.zeros(4),
                           'torque_tv_after_settle': np.array([0.1, 0.3, np.nan, 0.2])},
               'wall_time_s': 1.0, 'trajectory_steps_per_s': 10.0}
    report = study.montecarlo_summary(outcome, T_c=4.0)
    assert (report['over_tc'], report['never_settled'], report['shadow_switches'],
            report['sliding_lost']) == (2, 1, 1, 1)
    assert report['peak_torque_norm'] == {'median': 2.5, 'max': 4.0}
    assert report['torque_tv_after_settle'] == {'median': 0.2, 'max': 0.3}


def test_design_bound_known_answers():
    T, T_c, p1, tol = 0.8, 4.0, 0.45, 1e-3
    # Already within tol at T: settled by T. Far away: the supremum T + T_c exp(-tol^p1).
    assert study.design_bound(T, T_c, p1, tol, [tol])[0] == pytest.approx(T)
    assert study.design_bound(T, T_c, p1, tol, [1e9])[0] == pytest.approx(
        study.design_bound_sup(T, T_c, p1, tol), abs=1e-9)
    assert study.design_bound_sup(T, T_c, p1, tol) == pytest.approx(
        0.8 + 4.0 * math.exp(-(1e-3) ** 0.45))
    r = 0.3
    assert study.design_bound(T, T_c, p1, tol, [r])[0] == pytest.approx(
        T + T_c * (math.exp(-tol ** p1) - math.exp(-r ** p1)))


def test_chunking_process_pool_and_dask_give_the_same_numbers(tmp_path):
    from distributed import LocalCluster

    scenario = study.study_scenario('gptsmc', duration=0.3)
    p0, w0 = study.initial_conditions(9, seed=4, omega_max=1.0)
    serial = study.run_batch(scenario, p0, w0, study.Runner(workers=1, progress=False))
    pool = study.run_batch(scenario, p0, w0,
                           study.Runner(workers=2, progress=False, chunk_size=4))
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol='tcp',
                      host='127.0.0.1', dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        dask = study.run_batch(scenario, p0, w0,
                               study.Runner(scheduler=cluster.scheduler_address,
                                            progress=False, chunk_size=2))
        # The command line takes the same cluster by its address.
        path = tmp_path / 'mc.json'
        assert main(['study', 'montecarlo', '--n', '3', '--duration', '0.2', '--no-progress',
                     '--scheduler', cluster.scheduler_address, '--json', str(path)]) == 0
        assert json.loads(path.read_text())['controllers']['gptsmc']['n'] == 3
    for other in (pool, dask):
        for key, values in serial['metrics'].items():
            np.testing.assert_array_equal(other['metrics'][key], values, err_msg=key)
    assert serial['trajectory_steps'] == dask['trajectory_steps'] == 9 * 300


def test_chattering_after_convergence_is_gone_with_the_default_delta():
    """The targets: upright TV after settling <= 5 N m/s, settling within 0.02 s, |x1| small."""
    from pendulum3d_ros.core.config import load_scenario

    exact = simulate(load_scenario('upright', parameters={'gptsmc.delta': 0.0})).summary
    fixed = simulate(load_scenario('upright')).summary
    assert exact['torque_tv_after_settle'] > 100.0         # the defect, ~965 N m/s
    assert fixed['torque_tv_after_settle'] <= 5.0
    assert abs(fixed['settling_time_s'] - exact['settling_time_s']) <= 0.02
    assert fixed['final_attitude_error'] <= 1e-6


def test_no_run_loses_the_sliding_through_180_degrees_with_the_lift():
    runner = study.Runner(workers=1, progress=False)
    kwargs = {'n': 150, 'seed': 3, 'runner': runner, 'omega_max': 3.0, 'duration': 2.0}
    lifted = study.montecarlo(['gptsmc'], **kwargs)['report']['controllers']['gptsmc']
    printed = study.montecarlo(['gptsmc'], lift_limit=None,
                               **kwargs)['report']['controllers']['gptsmc']
    assert lifted['shadow_switches'] == printed['shadow_switches'] >= 1
    assert printed['sliding_lost'] >= 1                    # eq. (10) as printed: s jumps
    assert lifted['sliding_lost'] == 0 and lifted['max_sliding_norm'] < 1e-3
    assert lifted['reanchors'] == 0


def test_montecarlo_cli_writes_the_issue_keys(tmp_path):
    path = tmp_path / 'mc.json'
    assert main(['study', 'montecarlo', '--controller', 'all', '--n', '6', '--seed', '1',
                 '--duration', '1.0', '--workers', '1', '--no-progress', '--json', str(path),
                 '--out', str(tmp_path / 'out')]) == 0
    report = json.loads(path.read_text())
    assert set(report['controllers']) == {'gptsmc', 'gsmc', 'gfntsmc'}
    for summary in report['controllers'].values():
        assert MC_KEYS <= set(summary)
        assert set(summary['settling_time_s']) == {'median', 'p90', 'p99', 'max'}
        assert set(summary['peak_torque_norm']) == {'median', 'max'}
        assert summary['n'] == 6
    assert (tmp_path / 'out' / 'montecarlo_cdf.png').stat().st_size > 10000
    assert '| gptsmc | 6 |' in (tmp_path / 'out' / 'montecarlo.md').read_text()


def test_sweep_cli_writes_the_issue_keys(tmp_path):
    path = tmp_path / 'sweep.json'
    assert main(['study', 'sweep', '--param', 'gptsmc.T', '--values', '0.4,3.8', '--n', '8',
                 '--duration', '4.6', '--workers', '1', '--no-progress', '--json', str(path),
                 '--out', str(tmp_path)]) == 0
    result = json.loads(path.read_text())
    assert result['param'] == 'gptsmc.T'
    assert [row['value'] for row in result['rows']] == [0.4, 3.8]
    for row in result['rows']:
        assert {'value', 'n', 'over_tc', 'settling_time_s', 'bound_s'} <= set(row)
        assert set(row['settling_time_s']) == {'median', 'max'}
        # The bound the README derives holds run by run (it is what the design gives).
        assert row['over_bound'] == 0
        assert row['settling_time_s']['max'] <= row['bound_s'] + 0.002
    assert result['rows'][1]['bound_s'] > result['rows'][0]['bound_s']
    # T = 3.8 s leaves x1' = -g_p1(x1) only 0.2 s before T_c: "within T_c" fails.
    assert result['rows'][0]['over_tc'] == 0
    assert result['rows'][1]['over_tc'] >= 1
    assert result['rows'][1]['settling_time_s']['max'] > 4.0
    assert (tmp_path / 'sweep_gptsmc_T.png').is_file()


def test_compare_tunes_each_rival_to_the_gptsmc_peak_torque(tmp_path):
    path = tmp_path / 'compare.json'
    assert main(['study', 'compare', '--duration', '1.0', '--pareto-points', '2',
                 '--workers', '1', '--no-progress', '--json', str(path),
                 '--out', str(tmp_path)]) == 0
    result = json.loads(path.read_text())
    for laws in result['scenarios'].values():
        target = laws['gptsmc']['peak_torque_norm']
        for law in ('gsmc', 'gfntsmc'):
            assert laws[law]['peak_torque_norm'] == pytest.approx(target, rel=0.01)
            assert {'settling_time_s', 'final_attitude_error', 'energy_u2',
                    'torque_tv'} <= set(laws[law])
    assert set(result['pareto']) == {'gptsmc', 'gsmc', 'gfntsmc'}
    assert (tmp_path / 'compare_pareto.png').is_file()


@pytest.mark.parametrize('argv, match', [
    (['montecarlo', '--scheduler', 'localhost:8786'], 'must be a Dask scheduler address'),
    (['sweep', '--param', 'gptsmc.nope', '--values', '1'],
     'gptsmc.nope: no node of the set has this parameter (did you mean'),
    (['sweep', '--param', 'gptsmc.T', '--values', '0.2,x'], 'must be numbers separated by'),
    (['sweep', '--param', 'gptsmc.T', '--values', '4.5'], 'T_c must exceed T'),
    (['sweep', '--param', 'lqr.k', '--values', '1'], 'must be one of gptsmc, gsmc, gfntsmc'),
    (['montecarlo', '--omega-max', '-1'], 'omega-max must be a finite number >= 0'),
])
def test_bad_study_input_is_refused_with_a_reason(argv, match, capsys):
    assert main(['study'] + argv + ['--n', '2', '--duration', '0.01', '--workers', '1',
                                    '--no-progress']) == 2
    err = capsys.readouterr().err
    assert match in err, err


def test_runner_refuses_bad_settings():
    with pytest.raises(ParameterError, match='workers must be >= 1'):
        study.Runner(workers=0)
    with pytest.raises(ParameterError, match='must be a Dask scheduler address'):
        study.Runner(scheduler='not an address')
