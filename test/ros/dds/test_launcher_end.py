"""
The nodes end with their launcher, whatever ends it, and the recorder still finishes its bag.

The launcher here stands in for `ros2 launch`: a plain Python process that starts the set's
executables as launch_ros starts them (each a child of its own, `--ros-args --params-file` the
scenario's file and the run's overrides) and then only waits. It passes no signal on: SIGTERM and
SIGKILL end it at once, as they end `ros2 launch` before it reaches its nodes. Every node has asked
the kernel for SIGTERM at its parent's death (node_process.signals.end_with_launcher), so each ends
through its own handler and the recorder writes metadata.yaml.
"""

import json
import os
import signal
import subprocess
import sys
import time

from helpers.bags import load_metadata
from helpers.processes import wait_for_log
from pendulum3d_ros.ros.environment import executable, ros_environment
from pendulum3d_ros.ros.node_set import NodeSet, STOP_TIMEOUT
from pendulum3d_ros.ros.processes import node_command, node_pids
import pytest


# Starts each command of argv[1] (JSON: [[log path, command...], ...]) and waits for good.
LAUNCHER = """
import json, subprocess, sys, time
children = []
for log, *command in json.loads(sys.argv[1]):
    children.append(subprocess.Popen(command, stdout=open(log, 'w'), stderr=subprocess.STDOUT))
print(json.dumps([child.pid for child in children]), flush=True)
while True:
    time.sleep(60)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().rsplit(')', 1)[1].split()[0] != 'Z'     # not a zombie
    except FileNotFoundError:
        return False


@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGKILL])
def test_the_nodes_end_with_their_launcher_and_the_bag_is_complete(
        tmp_path, domain_id, signum):
    bag_dir = tmp_path / 'bag'
    nodes = NodeSet.load('upright', duration=600.0, record=str(bag_dir))
    files = nodes.params_files(nodes.write_overrides(tmp_path))
    logs = {name: tmp_path / f'{name}.log' for name in nodes.executables()}
    commands = [[str(logs[name]), *node_command(name, files)] for name in nodes.executables()]
    env = ros_environment(domain_id)
    launcher = subprocess.Popen([sys.executable, '-c', LAUNCHER, json.dumps(commands)],
                                env=env, stdout=subprocess.PIPE, text=True)
    children = {}
    try:
        children = dict(zip(nodes.executables(), json.loads(launcher.stdout.readline())))
        deadline = time.monotonic() + 30
        while node_pids(tmp_path) != children and time.monotonic() < deadline:
            time.sleep(0.05)            # a child just forked has not yet run its node
        assert children == node_pids(tmp_path), 'the launcher started the set as children'
        wait_for_log(logs['plant'], 'subscribers matched: starting', timeout=120)
        wait_for_log(logs['recorder'], 'recording /state', timeout=60)
        launcher.send_signal(signum)
        assert launcher.wait(timeout=10) == -signum
        ended = time.monotonic()
        deadline = ended + STOP_TIMEOUT + 10     # a hang guard: node_process bounds each end
        while any(_alive(pid) for pid in children.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = {name: pid for name, pid in children.items() if _alive(pid)}
        assert not left, f'still running after the launcher died: {left}'
        print(f'every node ended {time.monotonic() - ended:.2f} s after the launcher')
    finally:
        for pid in children.values():
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if launcher.poll() is None:
            launcher.kill()
        launcher.wait()
    for name in children:
        text = logs[name].read_text()
        assert 'final report: ' in text, f'{name} did not end through its handler:\n{text}'
    metadata = load_metadata(bag_dir)
    assert metadata['message_count'] > 0
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in metadata['topics_with_message_count']}
    assert counts.get('/state', 0) > 0, counts
    done = subprocess.run([str(executable('pendulum3d')), 'bag', 'info', str(bag_dir)],
                          capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 0, done.stderr
    assert '/state' in done.stdout


def test_a_node_whose_launcher_has_already_ended_does_not_start(tmp_path, domain_id):
    # The launcher's pid (LAUNCHER_ENV, as `pendulum3d run` sets it) is not the node's parent.
    from pendulum3d_ros.ros.node_process.signals import LAUNCHER_ENV
    nodes = NodeSet.load('upright')
    files = nodes.params_files(nodes.write_overrides(tmp_path))
    gone = subprocess.Popen(['true'])
    gone.wait()
    env = {**ros_environment(domain_id), LAUNCHER_ENV: str(gone.pid)}
    done = subprocess.run(node_command('reference', files), env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 128 + signal.SIGTERM, done.stderr
    assert f'its launcher (pid {gone.pid}) has ended: not starting' in done.stderr
