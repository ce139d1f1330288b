"""
`pendulum3d study tune`: a tiny specification end to end, an infeasible one, the coordinates.

The tuned params file is loaded as `run/simulate --scenario FILE` load it; the study's numbers
for its first start equal an offline `simulate` of that start with the file, and one lockstep
run of the file over DDS equals the offline run of it.
"""

from dataclasses import replace
import json
from pathlib import Path

from helpers import run_keeping_samples
import numpy as np
from pendulum3d_ros.analysis import tune
from pendulum3d_ros.cli.main import main
from pendulum3d_ros.core.config import (initial_state_from_values, load_scenario,
                                        read_params_file)
from pendulum3d_ros.core.controllers import ControllerConfig
from pendulum3d_ros.core.simulation import dt_nanoseconds, simulate
import pytest
from scipy.spatial.transform import Rotation

STUDY = Path(__file__).resolve().parents[1] / 'docs' / 'study'
# The paper's gains, in the first population, settle these starts within 3 s: feasible.
TINY = ['study', 'tune', '--controller', 'gptsmc', '--settle-within', '3.0', '--saturation',
        '400', '--n', '3', '--search-n', '2', '--generations', '1', '--popsize', '1',
        '--margin', '0.1', '--duration', '3.5', '--seed', '5', '--workers', '1',
        '--no-progress']


@pytest.fixture(scope='module')
def tuned(tmp_path_factory):
    folder = tmp_path_factory.mktemp('tune')
    out, report = folder / 'tuned.yaml', folder / 'tuned.json'
    assert main(TINY + ['--fraction', '0.3', '--out', str(out), '--json', str(report)]) == 0
    return out, json.loads(report.read_text())


def test_the_tuned_file_loads_with_the_gains_found_and_the_saturation(tuned):
    path, report = tuned
    scenario = load_scenario(str(path))
    assert scenario.controller.kind.value == 'gptsmc'
    gains = scenario.controller.gptsmc
    for name, value in report['gains'].items():
        assert getattr(gains, name.partition('.')[2]) == value
    assert gains.T < gains.T_c and 0.0 < gains.p1 < 0.5
    assert scenario.perturbation.saturation == 400.0
    assert set(read_params_file(path)) >= {'plant', 'controller', 'reference'}
    assert report['feasible'] and report['controllers']['gptsmc tuned']['n'] == 3


def test_the_studys_numbers_for_one_start_equal_an_offline_run_of_the_tuned_file(tuned):
    path, report = tuned
    first = report['controllers']['gptsmc tuned']['first_start']
    scenario = load_scenario(str(path), duration=report['duration'])
    scenario = replace(scenario, initial_state=(tuple(first['p0']), tuple(first['w0'])))
    summary = simulate(scenario, settle_tol=report['settle_tol'],
                       lift_limit=report['lift_limit']).summary
    for key in ('settling_time_s', 'peak_torque_norm', 'final_attitude_error'):
        assert summary[key] == pytest.approx(first[key], rel=1e-9, abs=1e-12), key


def test_an_infeasible_specification_is_refused_with_the_best_found(tmp_path, capsys):
    out = tmp_path / 'never.yaml'
    # 2 N m cannot hold 30 kg at 0.22 m off upright (66 N m horizontal), let alone in 0.5 s.
    args = {'400': '2', '3.0': '0.5', '3.5': '0.7'}
    assert main([args.get(a, a) for a in TINY] + ['--out', str(out)]) == 3
    err = capsys.readouterr().err
    assert 'infeasible: 0.000 of 3 starts settle within 0.5 s, the specification asks 1' in err
    assert 'best found: gptsmc.T_c = ' in err and not out.exists()


@pytest.mark.parametrize('law', sorted(tune.SPACES))
def test_every_point_of_the_search_box_is_a_valid_design(law):
    rng = np.random.default_rng(1)
    box = tune.bounds(law)
    for _ in range(50):
        x = [rng.uniform(low, high) for low, high in box]
        gains = tune.decode(law, x)
        ControllerConfig().with_values({'controller': law, **gains})    # raises if invalid
        np.testing.assert_allclose(tune.encode(law, gains), x, rtol=1e-12)


def test_a_bad_specification_is_refused_naming_the_option():
    with pytest.raises(ValueError, match='--fraction must lie in'):
        tune.Spec(controller='gptsmc', fraction=1.5)


@pytest.mark.dds
def test_the_tuned_file_over_dds_from_the_studys_first_start_gives_its_numbers(
        tuned, domain_id, tmp_path):
    check_over_dds(*tuned, domain_id, tmp_path)


@pytest.mark.dds
@pytest.mark.parametrize('name', ['upright-u60', 'tracking-2s'])
def test_each_committed_tuned_file_over_dds_gives_the_studys_numbers(name, domain_id,
                                                                     tmp_path):
    path = STUDY / 'tune' / f'{name}.yaml'
    check_over_dds(path, json.loads((STUDY / f'tune-{name}.json').read_text()), domain_id,
                   tmp_path)


def check_over_dds(path, report, domain_id, tmp_path):
    """Run `path` over DDS from the study's first start: the offline run, the study's numbers."""
    first = report['controllers'][f'{report["spec"]["controller"]} tuned']['first_start']
    # The plant node starts from Euler 1-2-3 angles: scipy's intrinsic 'XYZ' (attitude.py).
    angles = Rotation.from_mrp(first['p0']).as_euler('XYZ', degrees=True)
    start = {'initial.euler123_deg': [float(a) for a in angles],
             'initial.rate': [float(w) for w in first['w0']], 'torque_timeout': 120.0}
    duration = report['duration']
    outcome = run_keeping_samples(str(path), duration=duration, domain=domain_id,
                                  logs=str(tmp_path), viz=False, parameters=start)
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0}
    scenario = load_scenario(str(path), duration=duration)
    scenario = replace(scenario, initial_state=initial_state_from_values(start))
    series = simulate(scenario).series
    dt_ns = dt_nanoseconds(scenario.dt)
    for topic, name in (('torque', 'u'), ('attitude_mrp', 'p')):
        got = outcome.samples[topic]
        assert len(got) > 10, topic
        worst = max(np.abs(np.subtract(v, getattr(series, name)[ns // dt_ns])).max()
                    for ns, v in got.items())
        assert worst < 1e-9, (topic, worst)
    if first['settling_time_s'] is None:
        assert outcome.summary['settling_time_s'] is None
    else:
        assert outcome.summary['settling_time_s'] == pytest.approx(first['settling_time_s'],
                                                                   abs=1e-9)
    if report['spec']['saturation'] > 0.0:
        # The controller's run summary counts the law's torque; the plant applies it clipped.
        applied = outcome.samples['applied_torque'].values()
        assert max(np.linalg.norm(u) for u in applied) <= first['peak_torque_norm']
    else:
        assert outcome.summary['peak_torque_norm'] == pytest.approx(
            first['peak_torque_norm'], rel=1e-9)
