"""
The run specification (`plumbing/run_spec.py`) and what is derived from it.

`pendulum3d run`'s options, the launch file's arguments and the overrides the nodes read come
from the one declaration of each field: they agree in names, defaults and ranges, and `run`
and the launch file make the same decisions (processes, overrides) for every mode.
"""

import argparse
import math

from pendulum3d_ros.cli import run as run_cli
from pendulum3d_ros.cli.main import build_parser, main
from pendulum3d_ros.core.config import load_scenario, read_params_file, scenario_path
from pendulum3d_ros.core.controllers import GptsmcGains
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.node_param_table import by_name
from pendulum3d_ros.core.node_param_table import Mode
from pendulum3d_ros.plumbing import run_spec
from pendulum3d_ros.plumbing.run_spec import RunSpec, spec_params
from pendulum3d_ros.ros.node_set import from_launch_arguments, LAUNCH_ARGUMENTS, NodeSet
from pendulum3d_ros.ros.node_set import NOT_LAUNCHED
import pytest
import yaml

#: Fields whose run option is spelled otherwise than --name (the option's own default noted).
SPELLED = {'viz': '--no-viz', 'composed': '--composed', 'domain': '--domain-id',
           'parameters': '--set', 'foxglove_port': '--foxglove-port'}
#: The nodes' parameters the run's fields become (node, parameter).
NODE_PARAMETER = {'settle_tol': ('controller', 'settle_tol'),
                  'realtime_priority': ('plant', 'realtime_priority'),
                  'rate': ('plant', 'rate'), 'duration': ('plant', 'duration'),
                  'dt': ('plant', 'dt')}


def _run_actions():
    parser = build_parser(['run'])
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [a for a in sub.choices['run']._actions if a.dest != 'help']


def test_run_options_launch_arguments_and_node_parameters_agree_with_the_spec():
    every = _run_actions()
    actions = {a.dest: a for a in every}
    launch = {name: default for name, default, _ in LAUNCH_ARGUMENTS}
    for param in spec_params():
        action = actions[param.name]
        flag = SPELLED.get(param.name, '--' + param.name.replace('_', '-'))
        assert flag in [o for a in every if a.dest == param.name for o in a.option_strings]
        if param.name not in ('foxglove_port', 'parameters'):
            assert action.default == param.default, param.name
        if param.name not in NOT_LAUNCHED:
            assert run_spec.from_text(param.name, launch[param.name]) == (
                None if param.default == () else param.default), param.name
        if param.low is not None:
            parse = action.type
            assert parse(repr(param.low)) == param.low
            beyond = () if math.isinf(param.high) else (param.high * 2 + 1,)   # inf: no bound
            for outside in (param.low - max(abs(param.low), 1.0), *beyond):
                with pytest.raises(argparse.ArgumentTypeError, match='outside'):
                    parse(repr(run_spec.field_types()[param.name](outside)))
        if param.name in NODE_PARAMETER:
            node, name = NODE_PARAMETER[param.name]
            declared = by_name(node)[name]
            assert (declared.low, declared.high) == (param.low, param.high) or \
                param.name == 'rate', param.name
    assert set(launch) == {p.name for p in spec_params()} - set(NOT_LAUNCHED)


def test_every_spec_default_is_the_nodes_default():
    spec = NodeSet.load('upright', viz=False)
    plant, controller = spec.overrides()['plant'], spec.overrides()['controller']
    assert controller['settle_tol'] == by_name('controller')['settle_tol'].default
    assert plant['realtime_priority'] == by_name('plant')['realtime_priority'].default
    assert plant['rate'] == by_name('plant')['rate'].default
    assert plant['mode'] == by_name('plant')['mode'].default


@pytest.mark.parametrize('options, texts', [
    ([], {}),
    (['--mode', 'lockstep'], {'mode': 'lockstep'}),
    (['--mode', 'realtime'], {'mode': 'realtime'}),
    (['--mode', 'realtime', '--separate'], {'mode': 'realtime', 'composed': 'false'}),
    (['--mode', 'lockstep', '--composed'], {'mode': 'lockstep', 'composed': 'true'}),
    (['--rate', '2', '--no-viz'], {'rate': '2', 'viz': 'false'}),
    (['--set', 'gptsmc.kappa=1', '--set', 'plant.mass=40'],
     {'parameters': 'gptsmc.kappa=1 plant.mass=40'}),
])
def test_run_and_the_launch_file_decide_alike_in_every_mode(options, texts):
    args = build_parser(['run']).parse_args(['run', *options])
    by_run = NodeSet.of(run_cli.spec_from_args(args))
    by_launch = from_launch_arguments(texts)
    assert by_run == by_launch
    assert by_run.executables() == by_launch.executables()
    assert by_run.overrides() == by_launch.overrides()


def test_real_time_is_composed_by_run_and_by_the_launch_file():
    assert from_launch_arguments({'mode': 'realtime'}).executables() == ('composed', 'viz')
    args = build_parser(['run']).parse_args(['run', '--mode', 'realtime'])
    assert run_cli.spec_from_args(args).composed


def test_the_bags_custom_data_reads_back_into_the_spec(tmp_path):
    nodes = NodeSet.load('tracking', controller='gsmc', mode='realtime', settle_tol=0.01,
                         parameters={'gptsmc.kappa': 0.5}, record=str(tmp_path / 'bag'))
    custom = nodes.custom_data()
    recorded = run_spec.Recorded.of(custom)
    back = recorded.spec
    assert back == nodes.resolved() and recorded.custom_data() == custom
    assert back.mode is Mode.REALTIME and back.settle_tol == 0.01
    assert back.assignments() == {'gptsmc.kappa': 0.5}
    assert recorded.T_c == nodes.scenario.controller.gptsmc.T_c
    # A bag of another tool: T_c and settle_tol are the GPTSMC's and the controller's defaults.
    bare = run_spec.Recorded.of({'scenario': 'upright', 'note': 'kept out'})
    assert bare.T_c is None and bare.t_c == GptsmcGains().T_c
    assert bare.given == {'scenario', 'note'}
    assert bare.spec.settle_tol == by_name('controller')['settle_tol'].default


@pytest.mark.parametrize('fields, refusal', [
    ({'mode': 'realtime', 'rate': 2.0}, 'paces lockstep'),
    ({'rate': math.inf}, r'rate must lie in \[0, 1e\+06\]'),
    ({'compression': 'lz4'}, "compression 'lz4' is none of none | zstd"),
    ({'settle_tol': 0.0}, 'settle_tol must lie in'),
    ({'mode': 'fast'}, "mode 'fast' is none of lockstep | realtime"),
])
def test_each_rule_is_checked_once_by_the_spec(fields, refusal):
    with pytest.raises(ParameterError, match=refusal):
        RunSpec(**fields)


def test_a_recording_is_never_overwritten(tmp_path):
    with pytest.raises(ParameterError, match='refusing to overwrite'):
        RunSpec(record=str(tmp_path)).check_new_recording()


def test_set_model_mass_runs_a_40_kg_plant_as_a_params_file_does(tmp_path):
    from pendulum3d_ros.core.simulation import simulate
    values = yaml.safe_load(scenario_path('upright').read_text())
    values['/**']['ros__parameters']['model']['mass'] = 40.0
    heavy = tmp_path / 'heavy.yaml'
    heavy.write_text(yaml.safe_dump(values))
    assert read_params_file(heavy)['plant']['model.mass'] == 40.0
    by_file = simulate(load_scenario(str(heavy), duration=2.0)).summary
    for name in ('plant.mass', 'model.mass'):
        by_set = load_scenario('upright', duration=2.0, parameters={name: 40})
        assert by_set.plant.mass == 40.0
        summary = simulate(by_set).summary
        for key in ('final_attitude_error', 'peak_torque_norm', 'max_sliding_norm'):
            assert summary[key] == by_file[key], key
    nominal = simulate(load_scenario('upright', duration=2.0)).summary
    assert nominal['peak_torque_norm'] != by_file['peak_torque_norm']


COMMANDS = [
    ['simulate', '--duration', '0.01'],
    ['compare', '--scenario', 'upright', '--controller', 'gsmc', '--duration', '0.01'],
    ['run', '--duration', '0.01'],
    ['study', 'montecarlo', '--n', '2', '--duration', '0.01', '--workers', '1',
     '--no-progress'],
    ['study', 'sweep', '--param', 'gptsmc.T_c', '--values', '4', '--n', '2', '--duration',
     '0.01', '--workers', '1', '--no-progress'],
    ['study', 'robustness', '--perturb', 'mass_scale', '--values', '1', '--n', '2',
     '--duration', '0.01', '--workers', '1', '--no-progress'],
]


@pytest.mark.parametrize('command', COMMANDS, ids=lambda c: ' '.join(c[:2]))
@pytest.mark.parametrize('name, near', [('nope', ''), ('nope.x', ''),
                                        ('gptsmc.kapa', 'gptsmc.kappa'),
                                        ('plant.mas', 'model.mass')])
def test_set_refuses_a_name_no_node_has_on_every_command(command, name, near, capsys):
    assert main([*command, '--set', f'{name}=1']) == 2
    err = capsys.readouterr().err
    assert f'error: {name}: no node of the set has this parameter' in err, err
    assert near in err and err.count('\n') == 1, err


def test_set_refuses_a_value_of_another_kind_and_what_the_run_sets(capsys):
    for name in ('compression', 'recorder.max_bag_size'):
        assert main(['simulate', '--set', f'{name}=1']) == 2
        assert f"{name}: the recorder's parameters are the run's (--record" in \
            capsys.readouterr().err
    assert main(['simulate', '--set', 'gptsmc.kappa=abc']) == 2
    assert 'gptsmc.kappa must be a double' in capsys.readouterr().err
    assert main(['simulate', '--set', 'duration=3']) == 2
    assert "duration is the run's (--duration)" in capsys.readouterr().err


def test_a_bags_custom_data_is_read_back_as_the_runs_spec(tmp_path):
    from pendulum3d_ros.analysis.recording import recorded
    from pendulum3d_ros.core.exceptions import BagError
    nodes = NodeSet.load('upright', controller='gsmc', parameters={'gsmc.c': 2.0},
                         record=str(tmp_path / 'bag'))
    spec = recorded(nodes.custom_data(), tmp_path / 'bag').spec
    assert spec == nodes.resolved() and spec.assignments() == {'gsmc.c': 2.0}
    assert recorded({'scenario': 'upright', 'wall_time_s': '3'}, 'b').spec == RunSpec()
    with pytest.raises(BagError, match="bag b: custom_data dt:='fast' is not a number"):
        recorded({'dt': 'fast'}, 'b')
