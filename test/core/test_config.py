"""Scenario files: what they hold and what they refuse."""

import math

from pendulum3d_ros.core.config import load_scenario, read_params_file, scenario_path
from pendulum3d_ros.core.exceptions import ConfigError, ParameterError
from pendulum3d_ros.core.reference import ConstantReference, SinusoidReference
import pytest


def test_paper_values():
    upright = load_scenario('upright')
    assert upright.plant.mass == 30.5 and upright.dt == 0.001
    assert upright.plant.inertia == ((5.3, 0, 0), (0, 9.5, 0), (0, 0, 14.5))
    assert upright.plant.r_cm == (0.0, 0.0, 0.22)
    assert isinstance(upright.reference, ConstantReference)
    gains = upright.controller.gptsmc
    assert (gains.T_c, gains.p1, gains.T, gains.epsilon) == (4.0, 0.45, 0.8, 0.001)
    assert gains.kappa == pytest.approx(upright.plant.disturbance.bound() + 0.05, abs=1e-4)
    tracking = load_scenario('tracking')
    assert isinstance(tracking.reference, SinusoidReference)
    assert tracking.reference.frequency == (0.5, 0.6, 0.4)


def test_wildcard_block_reaches_every_node():
    values = read_params_file(scenario_path('upright'))
    for node in ('plant', 'controller', 'reference'):
        assert values[node]['use_sim_time'] is True
        assert values[node]['model.mass'] == 30.5


def write(tmp_path, text):
    path = tmp_path / 'scenario.yaml'
    path.write_text(text)
    return str(path)


def params_with(tmp_path, old, new):
    text = scenario_path('upright').read_text()
    assert old in text
    return write(tmp_path, text.replace(old, new))


@pytest.mark.parametrize('old, new, error, match', [
    ('dt: 0.001', 'dt: 0.0', ParameterError, r'dt must be > 0, got 0'),
    ('dt: 0.001', 'dt: -0.001', ParameterError, r'dt must be > 0'),
    ('dt: 0.001', 'dt: .nan', ParameterError, r'dt must be finite'),
    ('mass: 30.5', 'mass: .inf', ParameterError, r'model.mass must be finite'),
    ('0.0, 9.5, 0.0', '0.0, -9.5, 0.0', ParameterError,
     r'model.inertia must be positive definite'),
    ('T_c: 4.0', 'T_c: 0.8', ParameterError, r'gptsmc.T_c must exceed T'),
    ('p1: 0.45', 'p1: 0.5', ParameterError, r'gptsmc.p1 must lie in \(0, 0.5\), got 0.5'),
    ('kappa: 0.2232                      # |d|', 'kappa: 0.0 #', ParameterError,
     r'gptsmc.kappa must be > 0'),
    ('controller: gptsmc', 'controller: lqr', ParameterError,
     r'controller must be one of gptsmc, gsmc, gfntsmc'),
    ('integrator: euler', 'integrator: rk45', ParameterError,
     r'integrator must be one of euler, rk4'),
    ('shape: constant', 'shape: square', ParameterError, r'shape must be one of'),
])
def test_bad_values_refused(tmp_path, old, new, error, match):
    with pytest.raises(error, match=match):
        load_scenario(params_with(tmp_path, old, new))


def test_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match='unknown scenario'):
        load_scenario('sideways')
    with pytest.raises(ConfigError, match='not valid YAML'):
        load_scenario(write(tmp_path, 'plant: [unclosed'))
    with pytest.raises(ConfigError, match="node 'plant' has no ros__parameters"):
        load_scenario(write(tmp_path, 'plant: {dt: 1}'))


def test_a_recorder_section_is_checked_as_the_recorder_declares_it(tmp_path):
    # The recorder's parameters are NODE_PARAMS' too (string arrays, a type-only output).
    good = write(tmp_path, 'recorder:\n  ros__parameters:\n    output: runs/x\n'
                 "    topics: [x1, s]\n    exclude_topics: ['/rosout']\n    chunk_size: 4096\n")
    values = read_params_file(good)['recorder']
    assert values['topics'] == ['x1', 's'] and values['chunk_size'] == 4096
    assert values['exclude_topics'] == ['/rosout'] and values['compression'] == 'none'
    for bad, match in (('topics: [1, 2]', 'topics must be a string array'),
                       ('output: 3', 'output must be a string'),
                       ('chunk_sizes: 4096', "has no parameter 'chunk_sizes'")):
        with pytest.raises(ConfigError, match=match):
            read_params_file(write(tmp_path, f'recorder:\n  ros__parameters:\n    {bad}\n'))


def test_initial_conditions_from_euler():
    p0, w0 = load_scenario('upright').initial_state
    assert w0 == (0.0, 0.0, 0.0)
    assert math.isclose(sum(v * v for v in p0), 0.9849222851958661 ** 2 + 2 * 0.0861695344 ** 2,
                        rel_tol=1e-8)
