"""
The params files as the other readers read them: every double a float to PyYAML too.

The nodes read `--params-file` with rcl's parser, which takes `1e-6` for a double; PyYAML (YAML
1.1), which `ros2 param load` reads a file with (rclpy's `parameter_dict_from_yaml_file`),
takes it for a string. So every value whose parameter is a double (its spec's default is a
float) must be a float to PyYAML: in config/*.yaml and in the overrides the launcher writes.
That reader then turns each value into text with str() and reads it again, which makes the
string '1e-06' of gptsmc.delta = 1.0e-6 whatever the file's spelling (ros2/rclpy#1672); the
nodes take such a text for the number it spells (`params.numbers_from_text`), checked here
through the same function and parameter service call as `ros2 param load /controller FILE`.
"""

from pathlib import Path

from pendulum3d_ros.ros import params
from pendulum3d_ros.ros.node_set import NodeSet
from pendulum3d_ros.ros.nodes import controller, plant, reference, viz
import pytest
import rclpy
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file
import yaml

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / 'config').glob('*.yaml'))
SPECS = {'plant': plant.SPECS, 'controller': controller.SPECS, 'reference': reference.SPECS,
         'viz': viz.SPECS}
UNDECLARED = {'use_sim_time'}      # rclpy's own


def _flat(values: dict, prefix: str = '') -> dict:
    """Return the dotted names and values of a ros__parameters block."""
    found = {}
    for name, value in values.items():
        if isinstance(value, dict):
            found.update(_flat(value, f'{prefix}{name}.'))
        else:
            found[f'{prefix}{name}'] = value
    return found


def _type_problems(section: str, values: dict) -> list:
    """Return the values of `section` that PyYAML does not read as their parameter's type."""
    nodes = list(SPECS) if section == '/**' else [section]
    problems = []
    for name, value in _flat(values).items():
        specs = [s for node in nodes for s in SPECS[node] if s.name == name]
        if not specs:
            if name not in UNDECLARED:
                problems.append(f'{section}: {name} is declared by no node')
            continue
        for spec in specs:
            default = spec.default
            if isinstance(default, float):
                ok = type(value) is float
            elif isinstance(default, (tuple, list)) and all(type(d) is float for d in default):
                ok = isinstance(value, list) and all(type(v) is float for v in value)
            else:
                ok = type(value) is type(default)
            if not ok:
                problems.append(f'{section}: {name} = {value!r} is a {type(value).__name__} '
                                f'to PyYAML; its parameter is a {type(default).__name__}')
    return problems


def test_every_scenario_file_is_checked():
    assert [f.name for f in FILES] == ['tracking.yaml', 'upright.yaml']


@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_every_double_in_the_params_files_is_a_float_to_pyyaml(path):
    data = yaml.safe_load(path.read_text(encoding='utf-8'))
    assert set(data) == {'/**', 'plant', 'controller', 'reference'}
    problems = [p for section, block in data.items()
                for p in _type_problems(section, block['ros__parameters'])]
    assert not problems, '\n'.join(problems)
    assert _flat(data['controller']['ros__parameters'])['gptsmc.delta'] == 1e-6


def test_the_launchers_overrides_are_typed_for_pyyaml(tmp_path):
    # From the command line (`--set`, read as YAML 1.1): an integer and a text for doubles.
    given = {'gptsmc.kappa': 1, 'gptsmc.delta': '1e-6', 'gptsmc.variant': 'printed'}
    nodes = NodeSet.load('upright', parameters={**given, 'torque_timeout': 5.0},
                         record=str(tmp_path / 'x'), monitor=True)
    data = yaml.safe_load(nodes.write_overrides(tmp_path).read_text(encoding='utf-8'))
    problems = [p for section, block in data.items() if section in SPECS or section == '/**'
                for p in _type_problems(section, block['ros__parameters'])]
    assert not problems, '\n'.join(problems)
    law = data['controller']['ros__parameters']
    assert (law['gptsmc.kappa'], law['gptsmc.delta'], law['gptsmc.variant']) == (
        1.0, 1e-6, 'printed')


@pytest.fixture
def context(domain_id):
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context
    rclpy.try_shutdown(context=context)


def _load_like_ros2_param(node, path) -> dict:
    """Set `path` on `node` as `ros2 param load` does; return {name: (successful, reason)}."""
    results = {}
    for message in parameter_dict_from_yaml_file(str(path), True).values():
        if node.has_parameter(message.name):
            # The parameter service: one parameter at a time (parameter_service.py).
            result = node.set_parameters_atomically([Parameter.from_parameter_msg(message)])
            results[message.name] = (result.successful, result.reason)
    return results


@pytest.mark.dds
@pytest.mark.parametrize('path', FILES, ids=lambda p: p.name)
def test_ros2_param_load_sets_every_law_parameter(context, path):
    node = rclpy.create_node('controller', context=context, start_parameter_services=False)
    try:
        params.declare(node, controller.SPECS)
        node.set_parameters([Parameter('gptsmc.delta', value=0.5)])
        results = _load_like_ros2_param(node, path)
        laws = {s.name for s in controller.LAW_SPECS}
        assert laws <= set(results)
        refused = {n: r for n, r in results.items() if n in laws and not r[0]}
        assert not refused, refused
        delta = node.get_parameter('gptsmc.delta')
        assert delta.type_ == Parameter.Type.DOUBLE and delta.value == 1e-6
    finally:
        node.destroy_node()


@pytest.mark.dds
def test_texts_become_numbers_only_where_the_parameter_is_a_double(context):
    node = rclpy.create_node('typed', context=context, start_parameter_services=False)
    try:
        params.declare(node, [params.Spec('gain', 1.0, 'a double'),
                              params.Spec('weights', (1.0, 2.0), 'doubles'),
                              params.Spec('label', 'x', 'a string')])
        # Without the callback this is the refusal `ros2 param load` printed.
        bare = rclpy.create_node('bare', context=context, start_parameter_services=False)
        bare.declare_parameter('gain', 1.0)
        text = Parameter('gain', Parameter.Type.STRING, '1e-06')
        assert 'Wrong parameter type' in bare.set_parameters([text])[0].reason
        bare.destroy_node()
        assert node.set_parameters([text])[0].successful
        assert node.get_parameter('gain').value == 1e-6
        for value, expected in (('[0.0, 1e-06]', [0.0, 1e-6]), (['1e-05', '2e+20'], [1e-5, 2e20])):
            kind = Parameter.Type.STRING if isinstance(value, str) else Parameter.Type.STRING_ARRAY
            assert node.set_parameters([Parameter('weights', kind, value)])[0].successful
            assert list(node.get_parameter('weights').value) == expected
        for name, value in (('gain', 'fast'), ('gain', 'nan'), ('weights', '[1.0, x]')):
            result = node.set_parameters([Parameter(name, Parameter.Type.STRING, value)])[0]
            assert not result.successful and 'Wrong parameter type' in result.reason, value
        assert node.set_parameters([Parameter('label', value='1e-06')])[0].successful
        assert node.get_parameter('label').value == '1e-06'     # a string stays a string
    finally:
        node.destroy_node()
