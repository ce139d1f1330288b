"""
Parameters typed as ROS users type them, over real DDS: the set's nodes in their own processes.

An integer for a double parameter (a params file's ``300``, ``-p NODE:NAME:=300``,
``param set ... 1``) is that double; a value of another kind is refused naming the node, the
parameter, the type and the value, at start in one line with exit 2; a parameter that cannot
change while the node runs is read-only, so setting it is refused with the reason.
"""

import subprocess

from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.environment import executable
import pytest


TIMEOUT = 120


def _pendulum3d(domain_id, *args):
    # A new process on a loaded machine may need seconds to discover the node.
    return subprocess.run([str(executable('pendulum3d')), 'param', *args[:1], '--timeout', '60',
                           *args[1:]], env=environment.ros_environment(domain_id),
                          capture_output=True, text=True, timeout=TIMEOUT)


@pytest.fixture
def node(domain_id, tmp_path):
    """Start a node executable with arguments; yield a starter; end what it started."""
    started = []

    def start(name, *ros_args):
        proc = subprocess.Popen([str(executable(name)), '--ros-args', *ros_args],
                                env=environment.ros_environment(domain_id),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        started.append(proc)
        return proc
    yield start
    for proc in started:
        if proc.poll() is None:
            proc.terminate()
            proc.communicate(timeout=TIMEOUT)


def test_integers_for_doubles_are_taken_at_start_and_at_run_time(domain_id, tmp_path, node):
    params = tmp_path / 'gains.yaml'
    params.write_text('controller:\n  ros__parameters:\n    gptsmc:\n      kappa: 1\n')
    node('controller', '--params-file', str(params), '-p', 'controller:gptsmc.T_c:=5')
    got = _pendulum3d(domain_id, 'get', '/controller', 'gptsmc.kappa')
    assert got.returncode == 0 and 'Double value is: 1.0' in got.stdout, got
    got = _pendulum3d(domain_id, 'get', '/controller', 'gptsmc.T_c')
    assert 'Double value is: 5.0' in got.stdout, got
    done = _pendulum3d(domain_id, 'set', '/controller', 'gptsmc.kappa', '2')
    assert done.returncode == 0 and 'Set parameter successful' in done.stdout, done
    got = _pendulum3d(domain_id, 'get', '/controller', 'gptsmc.kappa')
    assert 'Double value is: 2.0' in got.stdout, got
    refused = _pendulum3d(domain_id, 'set', '/controller', 'gptsmc.kappa', 'abc')
    assert refused.returncode != 0
    assert "gptsmc.kappa = 'abc' refused" in refused.stdout + refused.stderr, refused


@pytest.mark.parametrize('name, given, said', [
    ('plant', 'plant:duration:=long', '[plant] error: node plant: parameter duration must be a '
     "double, got 'long' (string)"),
    ('plant', 'plant:duration:=-1.0', '[plant] error: node plant: Invalid parameter value '
     '(-1.0) for parameter. Reason: Parameter duration out of range'),
    # The recorder's parameters are declared as every node's (core.node_param_table.Recording).
    ('recorder', 'output:=5', 'node recorder: parameter output must be a string, got 5 '
     '(integer)'),
    ('recorder', 'chunk_size:=0', 'node recorder: Invalid parameter value (0) for parameter. '
     'Reason: Parameter chunk_size out of range'),
])
def test_a_wrong_kind_or_range_at_start_is_one_line_and_exit_2(node, name, given, said):
    proc = node(name, '-p', given)
    out, err = proc.communicate(timeout=TIMEOUT)
    assert proc.returncode == 2, err
    assert 'Traceback' not in err
    line = [text for text in err.splitlines() if 'error' in text.lower()]
    assert len(line) == 1 and said in line[0], err


def test_a_parameter_fixed_while_the_node_runs_is_refused_with_the_reason(domain_id, node):
    node('plant', '-p', 'plant:duration:=300')          # waits for its controller: runs on
    got = _pendulum3d(domain_id, 'get', '/plant', 'duration')
    assert 'Double value is: 300.0' in got.stdout, got
    refused = _pendulum3d(domain_id, 'set', '/plant', 'duration', '30.0')
    assert refused.returncode != 0
    assert ('duration = 30.0 refused: Trying to set a read-only parameter'
            in refused.stdout + refused.stderr), refused
