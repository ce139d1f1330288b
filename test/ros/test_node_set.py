"""
The node set's description (`ros/node_set.py`), which `pendulum3d run` and the launch file share.

There is no wheel of `launch`: the launch file runs here on stand-ins of the few launch and
launch_ros names it uses, which record what they are given, so that what it tells each node
is checked against the description; which value then reaches a node is rcl's doing, checked
with real nodes reading the same params files.
"""

import ast
import importlib.util
from pathlib import Path
import sys
import types

from helpers.paths import REPO
from pendulum3d_ros.core.config import scenario_path
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.ros import launch as launcher
from pendulum3d_ros.ros import node_set, processes
from pendulum3d_ros.ros.node_set import from_launch_arguments, LAUNCH_ARGUMENTS, NodeSet
import pytest

LAUNCH_FILE = REPO / 'launch' / 'pendulum3d.launch.py'
# The README's command: ros2 launch pendulum3d_ros pendulum3d.launch.py scenario:=tracking
# controller:=gsmc record:=B
README_ARGS = {'scenario': 'tracking', 'controller': 'gsmc', 'record': 'B'}


def test_the_launch_arguments_reach_each_nodes_own_section(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    nodes = from_launch_arguments(README_ARGS)
    sections = nodes.overrides()
    assert sections['controller']['controller'] == 'gsmc'
    assert 'state_queue_depth' not in sections['controller']          # lockstep
    assert sections['plant']['wait_for_recorders'] == 1
    assert sections['plant']['wait_for_monitors'] == 0               # no run monitor here
    assert sections['plant']['wait_for_viewers'] == 1                # viz:=true by default
    assert from_launch_arguments({**README_ARGS, 'viz': 'false'}).overrides()['plant'][
        'wait_for_viewers'] == 0
    assert sections['recorder']['output'] == str(tmp_path / 'B')
    custom = dict(item.split('=', 1) for item in sections['recorder']['custom_data'])
    assert custom == {'scenario': 'tracking', 'controller': 'gsmc', 'integrator': 'euler',
                      'dt': '0.001', 'duration': '20.0', 'mode': 'lockstep', 'rate': '0.0',
                      'T_c': '4.0', 'settle_tol': '0.001', 'composed': 'false',
                      'realtime_priority': '0', 'parameters': ''}
    assert nodes.executables() == ('controller', 'reference', 'viz', 'recorder', 'plant')
    assert nodes.params_files('o.yaml') == [str(scenario_path('tracking')), 'o.yaml']


def test_real_time_answers_the_newest_state():
    nodes = from_launch_arguments({'mode': 'realtime', 'realtime_priority': '10'})
    sections = nodes.overrides()
    assert sections['controller']['state_queue_depth'] == 1
    assert sections['plant']['mode'] == 'realtime'
    assert sections['plant']['realtime_priority'] == sections['controller'][
        'realtime_priority'] == 10


def test_the_launch_defaults_are_the_runs_defaults():
    assert from_launch_arguments({}) == NodeSet.load('upright', viz=True)
    assert NodeSet.load('upright').overrides()['plant']['duration'] == 20.0


def test_typed_launch_arguments():
    nodes = from_launch_arguments({'duration': '2.5', 'dt': '0.002', 'integrator': 'rk4',
                                   'viz': 'False', 'composed': 'true', 'max_bag_size': '5'})
    assert (nodes.scenario.duration, nodes.scenario.dt, nodes.scenario.integrator.value) == (
        2.5, 0.002, 'rk4')
    assert nodes.executables() == ('composed',) and nodes.driver == 'composed'
    assert nodes.spec.max_bag_size == 5


@pytest.mark.parametrize('arguments, refusal', [
    ({'viz': 'yes please'}, "viz:='yes please' is none of true | false"),
    ({'duration': 'long'}, "duration:='long' is not a number"),
    ({'max_bag_size': '1.5'}, "max_bag_size:='1.5' is not an integer"),
    ({'mode': 'fast'}, "mode 'fast' is none of lockstep | realtime"),
    ({'controller': 'pid'}, 'pid'),
])
def test_a_bad_launch_argument_is_refused_by_name(arguments, refusal):
    with pytest.raises(ParameterError, match=refusal.replace('|', r'\|')):
        from_launch_arguments(arguments)


def test_a_monitor_keeping_samples_is_waited_for_as_a_recorder():
    sections = NodeSet.load('upright', monitor=True, monitor_samples=True).overrides()
    assert (sections['plant']['wait_for_recorders'], sections['plant']['wait_for_monitors']) == (
        1, 0)
    # The run monitor alone reads no per-step topic: waited for on the controller's summary.
    sections = NodeSet.load('upright', monitor=True, settle_tol=0.01).overrides()
    assert (sections['plant']['wait_for_recorders'], sections['plant']['wait_for_monitors']) == (
        0, 1)
    assert sections['controller']['settle_tol'] == 0.01


def test_why_the_set_ends():
    nodes = NodeSet.load('upright')
    assert nodes.ending('plant', 0) == 'plant has finished the run'
    assert nodes.ending('controller', 0) == 'controller exited with 0: the set ends with it'
    assert nodes.ending('plant', -9) == 'plant exited with -9: the set ends with it'


def test_the_launcher_writes_the_shared_description():
    """
    `pendulum3d run` has no overrides of its own: run_node_set writes the NodeSet's.

    node_pids finds a run's nodes by that file's name on their command lines.
    """
    source = Path(launcher.__file__).read_text()
    assert '_write_overrides' not in source and 'custom_data' not in source
    assert 'nodes.write_overrides(' in source and 'NodeSet.of(' in source
    assert processes.OVERRIDES == node_set.OVERRIDES


class _Given:
    """Stands in for a launch class: keeps what it was constructed with."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Given):
    def perform(self, context):
        return context.launch_configurations[self.args[0]]


def _stand_ins(log_dir: Path) -> dict:
    """Return modules named as launch's and launch_ros's, holding the names the file uses."""
    names = {'launch': ['LaunchDescription'],
             'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'LogInfo',
                                'OpaqueFunction', 'RegisterEventHandler'],
             'launch.event_handlers': ['OnProcessExit'], 'launch.events': ['Shutdown'],
             'launch.logging': [], 'launch.substitutions': [], 'launch_ros': [],
             'launch_ros.actions': ['Node']}
    modules = {}
    for module, classes in names.items():
        modules[module] = types.ModuleType(module)
        for name in classes:
            setattr(modules[module], name, type(name, (_Given,), {}))
    modules['launch.logging'].launch_config = types.SimpleNamespace(log_dir=str(log_dir))
    modules['launch.substitutions'].LaunchConfiguration = _LaunchConfiguration
    return modules


def _load_launch_file(tmp_path, monkeypatch):
    for name, module in _stand_ins(tmp_path / 'log').items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('pendulum3d_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_launch_file_gives_each_node_the_scenario_then_the_overrides(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / 'log').mkdir()
    description = _load_launch_file(tmp_path, monkeypatch).generate_launch_description()
    *declared, opaque = description.args[0]
    assert [(d.args[0], d.kwargs['default_value']) for d in declared] == [
        (name, default) for name, default, _ in LAUNCH_ARGUMENTS]
    configurations = {name: default for name, default, _ in LAUNCH_ARGUMENTS}
    configurations.update(README_ARGS)
    context = types.SimpleNamespace(launch_configurations=configurations, is_shutdown=False)
    actions = opaque.kwargs['function'](context)
    nodes, handlers = actions[0::2], actions[1::2]
    expected = from_launch_arguments(README_ARGS)
    overrides = tmp_path / 'log' / node_set.OVERRIDES
    assert overrides.read_text() == expected.overrides_text()
    assert [n.kwargs['executable'] for n in nodes] == list(expected.executables())
    for node in nodes:
        assert node.kwargs['package'] == 'pendulum3d_ros'
        assert node.kwargs['parameters'] == [str(scenario_path('tracking')), str(overrides)]
        assert 'name' not in node.kwargs         # `composed` holds three nodes
    for node, handler in zip(nodes, handlers):
        on_exit = handler.args[0]
        assert on_exit.kwargs['target_action'] is node
        said, shutdown = on_exit.kwargs['on_exit'](types.SimpleNamespace(returncode=0), context)
        reason = expected.ending(node.kwargs['executable'], 0)
        assert said.kwargs['msg'] == shutdown.kwargs['event'].kwargs['reason'] == reason
        ending = types.SimpleNamespace(launch_configurations=configurations, is_shutdown=True)
        assert on_exit.kwargs['on_exit'](types.SimpleNamespace(returncode=-2), ending) is None


def test_the_launch_file_uses_no_substitution_that_some_jazzy_release_refuses():
    """Text in an OpaqueFunction: launch before 3.4.5 took no list in a PathJoinSubstitution."""
    tree = ast.parse(LAUNCH_FILE.read_text())
    imported = {alias.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                for alias in node.names}
    assert 'node_set' in imported and 'OpaqueFunction' in imported
    assert imported.isdisjoint({'PathJoinSubstitution', 'PythonExpression', 'ParameterValue'})


def test_the_rate_and_the_live_view_reach_the_plant_and_the_viz():
    live = NodeSet.load('upright', rate=1.0, foxglove_port=0, viz=True).overrides()
    assert live['plant']['rate'] == 1.0
    assert live['plant']['listener_window'] == 100          # 0.1 s of the live view at 1 ms
    assert live['viz'] == {'background': False, 'every_frame': False,
                           'initial.euler123_deg': [-180.0, 10.0, 10.0]}
    # A recorded lockstep run: every frame, drawn at normal scheduling (the loop waits for it).
    recorded = NodeSet.load('upright', record='bag', viz=True).overrides()['viz']
    assert recorded['every_frame'] and not recorded['background']
    free = NodeSet.load('upright', viz=False).overrides()
    assert free['plant']['rate'] == 0.0 and 'listener_window' not in free['plant']
    assert 'viz' not in free
    with pytest.raises(ParameterError, match='paces lockstep'):
        NodeSet.load('upright', mode='realtime', rate=1.0)
    with pytest.raises(ParameterError, match=r'rate must lie in \[0, 1e\+06\]'):
        NodeSet.load('upright', rate=float('inf'))


def test_the_reference_is_told_the_plants_clock_period():
    assert NodeSet.load('upright').overrides()['reference'] == {'clock_period': 10}
    sections = NodeSet.load('upright', parameters={'plant.clock_period': 25}).overrides()
    assert sections['plant']['clock_period'] == sections['reference']['clock_period'] == 25
