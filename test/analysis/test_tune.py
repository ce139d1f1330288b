"""
`pendulum3d study tune`: a tiny specification end to end, an infeasible one, the coordinates.

The tuned params file is loaded as `run/simulate --scenario FILE` load it; the study's numbers
for its first start equal an offline `simulate` of that start with the file, and one lockstep
run of the file over DDS equals the offline run of it.
"""

from dataclasses import replace

from analysis.conftest import TINY
from helpers.paths import REPO
import numpy as np
from pendulum3d_ros.analysis import tune
from pendulum3d_ros.cli.main import main
from pendulum3d_ros.core.config import load_scenario, read_params_file
from pendulum3d_ros.core.controllers import ControllerConfig
from pendulum3d_ros.core.simulation import simulate
import pytest

STUDY = REPO / 'results' / 'study'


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
