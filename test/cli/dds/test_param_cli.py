"""
`pendulum3d param` against a real node in another process, over loopback DDS.

Run as a script (`python test/cli/dds/test_param_cli.py NODE_NAME`, test/ on PYTHONPATH) this
file is the node: it declares a double `gain` with a FloatingPointRange [0, 10] and an on-set
callback that refuses 7.5 with a reason, plus parameters of the other types, prints `ready`
and spins.
"""

import os
import subprocess
import sys

from helpers.paths import REPO
from helpers.processes import claim_domains
from pendulum3d_ros.ros.environment import executable, ros_environment
import pytest


DOMAIN_ID = claim_domains()
TIMEOUT = 20.0
REFUSED_GAIN = 7.5
REFUSAL_REASON = f'gain {REFUSED_GAIN} is refused on purpose by the test node'


def _serve(node_name: str) -> None:
    import rclpy
    from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node(node_name)
    node.declare_parameter('gain', 1.0, ParameterDescriptor(
        description='a gain', floating_point_range=[
            FloatingPointRange(from_value=0.0, to_value=10.0, step=0.0)]))
    node.declare_parameter('count', 3)
    node.declare_parameter('label', 'hello')
    node.declare_parameter('enabled', True)
    node.declare_parameter('weights', [1.0, 2.0])
    node.declare_parameter('mass', 30.5, ParameterDescriptor(read_only=True))

    def refuse(parameters):
        for parameter in parameters:
            if parameter.name == 'gain' and parameter.value == REFUSED_GAIN:
                return SetParametersResult(successful=False, reason=REFUSAL_REASON)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(refuse)
    print('ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def _environment() -> dict:
    return ros_environment(domain_id=DOMAIN_ID)


@pytest.fixture(scope='module')
def node_name():
    """Start the test node in its own process; yield its name."""
    name = f'param_cli_test_{os.getpid()}'
    process = subprocess.Popen(
        [sys.executable, __file__, name], stdout=subprocess.PIPE, text=True,
        env={**_environment(), 'PYTHONPATH': os.pathsep.join(
            filter(None, [str(REPO / 'test'), os.environ.get('PYTHONPATH')]))})
    try:
        assert process.stdout.readline().strip() == 'ready', 'test node did not start'
        yield name
    finally:
        process.terminate()
        process.wait(timeout=TIMEOUT)


@pytest.fixture
def param():
    """Return a function that runs `param ARGS...` and returns the finished process."""
    def run(*args):
        return subprocess.run(
            [str(executable('pendulum3d')), 'param', *args], capture_output=True, text=True,
            env=_environment(), timeout=TIMEOUT)
    return run


def test_list_names_every_declared_parameter(param, node_name):
    done = param('list', node_name)
    assert done.returncode == 0, done.stderr
    names = [line.strip() for line in done.stdout.splitlines()]
    assert {'gain', 'count', 'label', 'enabled', 'weights', 'mass', 'use_sim_time'} <= set(names)
    assert names == sorted(names)
    assert all(line.startswith('  ') for line in done.stdout.splitlines())


def test_list_with_types(param, node_name):
    done = param('list', node_name, '--param-type')
    assert done.returncode == 0, done.stderr
    assert '  gain (type: double)' in done.stdout.splitlines()
    assert '  weights (type: double array)' in done.stdout.splitlines()


def test_set_integer_text_on_double_parameter_then_get(param, node_name):
    done = param('set', node_name, 'gain', '4')
    assert (done.returncode, done.stdout.strip()) == (0, 'Set parameter successful'), done.stderr
    done = param('get', node_name, 'gain')
    assert (done.returncode, done.stdout.strip()) == (0, 'Double value is: 4.0'), done.stderr
    done = param('get', node_name, 'gain', '--hide-type')
    assert done.stdout.strip() == '4.0'


def test_refusal_prints_the_reason_and_fails(param, node_name):
    param('set', node_name, 'gain', '2.5')
    done = param('set', node_name, 'gain', str(REFUSED_GAIN))
    assert done.returncode != 0
    assert done.stderr.strip() == f'Setting parameter failed: {REFUSAL_REASON}'
    assert param('get', node_name, 'gain', '--hide-type').stdout.strip() == '2.5'


def test_out_of_range_is_refused_by_rclpy(param, node_name):
    done = param('set', node_name, 'gain', '12')
    assert done.returncode != 0
    assert done.stderr.startswith('Setting parameter failed: Parameter gain out of range')
    assert 'Max: 10.0' in done.stderr


@pytest.mark.parametrize(('name', 'text', 'shown'), [
    ('count', '5', 'Integer value is: 5'),
    ('label', '42', 'String value is: 42'),
    ('label', 'two words', 'String value is: two words'),
    ('enabled', 'false', 'Boolean value is: False'),
    ('weights', '[3, 4.5]', 'Double values are: [3.0, 4.5]'),
    ('weights', '[7, 8]', 'Double values are: [7.0, 8.0]'),
])
def test_yaml_values_reach_the_declared_type(param, node_name, name, text, shown):
    done = param('set', node_name, name, text)
    assert done.returncode == 0, done.stderr
    assert param('get', node_name, name).stdout.strip() == shown


@pytest.mark.parametrize(('name', 'text', 'reason'), [
    ('count', '2.5', 'Wrong parameter type'),
    ('mass', '31.0', 'Trying to set a read-only parameter'),
    ('no_such_parameter', '1', 'no_such_parameter'),
])
def test_wrong_type_read_only_and_undeclared_are_refused(param, node_name, name, text, reason):
    done = param('set', node_name, name, text)
    assert done.returncode != 0
    assert done.stderr.startswith('Setting parameter failed: ')
    assert reason in done.stderr


def test_get_of_undeclared_parameter_fails(param, node_name):
    done = param('get', node_name, 'no_such_parameter')
    assert done.returncode != 0
    assert 'Parameter not set' in done.stderr


def test_describe_shows_range(param, node_name):
    done = param('describe', node_name, 'gain')
    assert done.returncode == 0, done.stderr
    assert '  Type: double' in done.stdout
    assert 'Min value: 0.0' in done.stdout and 'Max value: 10.0' in done.stdout


def test_node_that_does_not_answer_is_a_clear_error(param):
    done = param('set', '--timeout', '0.5', 'no_such_node_here', 'gain', '1.0')
    assert done.returncode not in (0, None)
    assert 'did not appear within 0.5 s' in done.stderr
    assert '/no_such_node_here' in done.stderr


def test_module_main_runs_without_the_dispatcher(node_name):
    done = subprocess.run(
        [sys.executable, '-m', 'pendulum3d_ros.cli.param', 'get', node_name, 'mass'],
        capture_output=True, text=True, env=_environment(), timeout=TIMEOUT)
    assert (done.returncode, done.stdout.strip()) == (0, 'Double value is: 30.5'), done.stderr


def test_console_script(node_name):
    done = subprocess.run(
        [str(executable('pendulum3d')), 'param', 'get', node_name, 'mass'], capture_output=True,
        text=True, env=_environment(), timeout=TIMEOUT)
    assert (done.returncode, done.stdout.strip()) == (0, 'Double value is: 30.5'), done.stderr


def test_python_api(node_name):
    from pendulum3d_ros.ros import param_client as param_cli

    with param_cli.ParameterClient(node_name, TIMEOUT, DOMAIN_ID) as client:
        results = client.set_values({'gain': 3, 'count': 9})
        assert all(r.successful for r in results.values()), results
        values = client.get(['gain', 'count'])
        assert values == {'gain': 3.0, 'count': 9}
        assert isinstance(values['gain'], float)
        refused = client.set_values({'gain': REFUSED_GAIN})['gain']
        assert (refused.successful, refused.reason) == (False, REFUSAL_REASON)
        assert 'gain' in client.list_names()
    with param_cli.ParameterClient('no_such_node_here', 0.2, DOMAIN_ID) as client:
        with pytest.raises(param_cli.ParameterServiceTimeout, match='did not appear'):
            client.get(['gain'])


if __name__ == '__main__':
    _serve(sys.argv[1])
