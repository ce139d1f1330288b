"""
Defaults in one place: a params file's gaps are filled alike offline and on the nodes.

The offline loader (`simulate`) and the nodes (`run`) both take every parameter a params file
leaves out from the core's dataclasses (core/node_param_table.py). Checked here without ROS (the
loader's values against the nodes' declared defaults, and the files it refuses) and over DDS:
a scenario file without one block runs the same offline and through the nodes.
"""

import copy

from pendulum3d_ros.core import config
from pendulum3d_ros.core.controllers import ControllerConfig
from pendulum3d_ros.core.exceptions import ConfigError, ParameterError
from pendulum3d_ros.core.plant import PlantParams
from pendulum3d_ros.core.reference import ConstantReference
from pendulum3d_ros.ros.nodes import controller, plant, reference, viz
import pytest
import yaml

NODES = {'plant': plant, 'controller': controller, 'reference': reference, 'viz': viz}


def write(tmp_path, document, name='scenario.yaml'):
    path = tmp_path / name
    path.write_text(document if isinstance(document, str) else yaml.safe_dump(document))
    return str(path)


def bare_file(tmp_path):
    """Return a params file that sets nothing (each checked node has an empty block)."""
    return write(tmp_path, {node: {'ros__parameters': {}} for node in NODES})


def declared_defaults(module) -> dict:
    """Return {name: default} as the node declares its parameters (lists for arrays)."""
    return {s.name: list(s.default) if isinstance(s.default, tuple) else s.default
            for s in module.SPECS}


@pytest.mark.parametrize('node', sorted(NODES))
def test_the_loaders_defaults_are_the_nodes_for_every_key(tmp_path, node):
    loaded = config.read_params_file(bare_file(tmp_path))[node]
    declared = declared_defaults(NODES[node])
    assert set(loaded) == set(declared)
    for name, default in declared.items():
        value = loaded[name]
        assert (list(value) if isinstance(value, tuple) else value) == default, name


def test_an_empty_file_is_the_dataclasses_defaults(tmp_path):
    scenario = config.load_scenario(bare_file(tmp_path))
    assert scenario.plant == PlantParams()
    assert scenario.plant.disturbance.bound() > 0.0      # the paper's d_b, as on the plant node
    assert scenario.controller == ControllerConfig()
    assert scenario.reference == ConstantReference()
    assert (scenario.dt, scenario.duration, scenario.integrator.value) == (0.001, 20.0, 'euler')
    # What the nodes build from their declared defaults.
    assert config.plant_from_values(declared_defaults(plant)) == scenario.plant
    assert config.controller_from_values(declared_defaults(controller)) == scenario.controller
    assert config.reference_from_values(declared_defaults(reference)) == scenario.reference
    assert config.initial_state_from_values(declared_defaults(plant)) == scenario.initial_state


#: What a scenario file sets for itself; its every other value is the default, written out.
OWN = {'upright': {'initial.euler123_deg': [-180.0, 10.0, 10.0]},
       'tracking': {'initial.euler123_deg': [-25.0, -35.0, 25.0], 'shape': 'sinusoid'}}


@pytest.mark.parametrize('name', config.SCENARIOS)
def test_a_scenario_file_sets_its_own_values_and_the_defaults(name):
    document = yaml.safe_load(config.scenario_path(name).read_text())
    for node, block in document.items():
        values = {}
        config._flatten('', block['ros__parameters'], values)
        node = node.lstrip('/')
        known = ({p.name: p for n in NODES for p in NODES[n].SPECS} if node == '**'
                 else {p.name: p for p in NODES[node].SPECS})
        for key, value in values.items():
            if key == 'use_sim_time':
                continue
            default = known[key].default
            expected = OWN[name].get(key, list(default) if isinstance(default, tuple)
                                     else default)
            assert value == expected, (node, key)
    assert config.read_params_file(config.scenario_path(name))     # and the loader takes it


def edited(changes: dict) -> dict:
    document = yaml.safe_load(config.scenario_path('upright').read_text())
    for node, values in changes.items():
        document.setdefault(node, {'ros__parameters': {}})['ros__parameters'].update(values)
    return document


@pytest.mark.parametrize('changes, match', [
    ({'controller': {'gptsmc': {'kapa': 0.3}}},
     r"node 'controller' has no parameter 'gptsmc.kapa' \(did you mean gptsmc.kappa"),
    ({'plant': {'torque_timout': 1.0}}, r"node 'plant' has no parameter 'torque_timout'"),
    ({'/**': {'model': {'masss': 1.0}}}, r"node '\*\*' has no parameter 'model.masss'"),
    ({'/**': {'model': {'mass': 30}}},
     r"node '\*\*': model.mass must be a double \(write 1.0, not 1\), got 30"),
    ({'plant': {'clock_period': 10.0}}, r"node 'plant': clock_period must be a integer"),
    ({'plant': {'initial': {'rate': [0, 0, 0]}}},
     r"node 'plant': initial.rate must be a double array"),
    ({'reference': {'shape': 1}}, r"node 'reference': shape must be a string"),
    ({'viz': {'background': 'yes'}}, r"node 'viz': background must be a bool"),
    ({'plnat': {'dt': 0.001}}, r"unknown node 'plnat'; known: plant, controller"),
])
def test_a_file_with_an_unknown_key_or_a_wrong_type_is_refused(tmp_path, changes, match):
    path = write(tmp_path, edited(changes))
    with pytest.raises(ConfigError, match=match) as caught:
        config.load_scenario(path)
    assert f'params file {path}' in str(caught.value)


def test_a_value_outside_the_nodes_range_is_refused_offline(tmp_path):
    path = write(tmp_path, edited({'/**': {'plot_period': 0}}))
    with pytest.raises(ParameterError, match=r'plot_period must lie in \[1, 1e\+06\], got 0 '
                                             rf"\(node 'plant', params file {path}\)"):
        config.load_scenario(path)


def test_the_other_nodes_blocks_are_left_to_them(tmp_path):
    path = write(tmp_path, edited({'recorder': {'output': '/tmp/x'}}))
    assert config.load_scenario(path).name == 'scenario'


def without(path: tuple) -> dict:
    """Return tracking.yaml without the block at `path` (node, then keys)."""
    document = copy.deepcopy(yaml.safe_load(config.scenario_path('tracking').read_text()))
    if len(path) == 1:
        del document[path[0]]
        return document
    block = document[path[0]]['ros__parameters']
    for key in path[1:-1]:
        block = block[key]
    if isinstance(path[-1], tuple):
        for key in path[-1]:
            del block[key]
    else:
        del block[path[-1]]
    return document


# Each block in turn; tracking, so that the reference's and the initial state's matter.
MISSING = {
    'disturbance': ('plant', 'disturbance'),
    'model': ('/**', 'model'),
    'gains': ('controller', 'gptsmc'),
    'law': ('controller', 'controller'),
    'reference': ('reference',),
    'sinusoid': ('reference', 'sinusoid'),
    'initial': ('plant', 'initial'),
    'timing': ('/**', ('dt', 'plot_period', 'command_batch')),
    'plant': ('plant',),
}
