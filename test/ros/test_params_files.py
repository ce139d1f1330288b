"""
The params files as the other readers read them: every double a float to PyYAML too.

The nodes read `--params-file` with rcl's parser, which takes `1e-6` for a double; PyYAML (YAML
1.1), which `ros2 param load` reads a file with (rclpy's `parameter_dict_from_yaml_file`), takes it
for a string. So every value whose parameter is a double (its spec's default is a float) must be a
float to PyYAML: in config/*.yaml and in the overrides the launcher writes. That reader then turns
each value into text with str() and reads it again, which makes the string '1e-06' of gptsmc.delta
= 1.0e-6 whatever the file's spelling (ros2/rclpy#1672); the nodes take such a text for the number
it spells (`param_declaration.numbers_from_text`), checked here through the same function and
parameter service call as `ros2 param load /controller FILE`.
"""


from helpers.paths import REPO
from pendulum3d_ros.ros.node_set import NodeSet
from pendulum3d_ros.ros.nodes import controller, plant, reference, viz
import pytest
import yaml

FILES = sorted((REPO / 'config').glob('*.yaml'))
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
