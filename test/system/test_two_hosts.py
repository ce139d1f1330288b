"""
The multi-host opt-out: plant and controller on two "hosts", DDS across a network between them.

Two network namespaces joined by a veth pair stand for two machines on a subnet of their own
(198.18.0.0/24, a benchmarking range that exists only inside the namespaces): the plant and
the recorder in one, controller and reference in the other, with
ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (the package's loopback profile then stays out) and
shared memory off, so that every sample crosses the veth. The lockstep run equals the offline
simulator as the single-host run does. Needs root (network namespaces).
"""

import os
import signal
import subprocess

from helpers.runs import offline_states
import numpy as np
from pendulum3d_ros import bag
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.core import config
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.ros.environment import executable, ros_environment
from pendulum3d_ros.ros.msg_convert import state_from_bytes
import pytest
import yaml


DURATION = 1.0
SUBNET = '198.18.0'


def ip(*args):
    subprocess.run(['ip', *args], check=True, capture_output=True, text=True, timeout=30)


@pytest.fixture
def two_hosts():
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root')
    tag = os.getpid() % 100000
    hosts = (f'p3d_plant_{tag}', f'p3d_ctrl_{tag}')
    links = (f'p3dp{tag}', f'p3dc{tag}')
    for host in hosts:
        ip('netns', 'add', host)
    try:
        ip('link', 'add', links[0], 'type', 'veth', 'peer', 'name', links[1])
        for n, (host, link) in enumerate(zip(hosts, links)):
            ip('link', 'set', link, 'netns', host)
            ip('-n', host, 'addr', 'add', f'{SUBNET}.{n + 1}/24', 'dev', link)
            ip('-n', host, 'link', 'set', 'lo', 'up')
            ip('-n', host, 'link', 'set', link, 'up')
            ip('-n', host, 'route', 'add', '224.0.0.0/4', 'dev', link)     # DDS discovery
        yield hosts, links
    finally:
        for host in hosts:
            subprocess.run(['ip', 'netns', 'delete', host], capture_output=True, timeout=30)


def rx_bytes(host: str, link: str) -> int:
    return int(subprocess.run(['ip', 'netns', 'exec', host, 'cat',
                               f'/sys/class/net/{link}/statistics/rx_bytes'],
                              check=True, capture_output=True, text=True).stdout)


def test_plant_and_controller_on_two_hosts_equal_the_offline_simulator(
        two_hosts, tmp_path, domain_id):
    (plant_host, controller_host), links = two_hosts
    env = ros_environment(domain_id,
                          base={**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'})
    env.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)     # conftest's, for this process only
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'         # no shared memory between the hosts
    record = tmp_path / 'bag'
    overrides = tmp_path / 'overrides.yaml'
    overrides.write_text(yaml.safe_dump({
        'plant': {'ros__parameters': {'duration': DURATION, 'wait_for_recorders': 1,
                                      'torque_timeout': 120.0}},
        'recorder': {'ros__parameters': {'output': str(record)}}}))
    params = ['--ros-args', '--params-file', str(config.scenario_path('upright')),
              '--params-file', str(overrides)]
    processes = {}

    def start(host, node):
        log = open(tmp_path / f'{node}.log', 'w')
        processes[node] = subprocess.Popen(
            ['ip', 'netns', 'exec', host, str(executable(node)), *params], env=env,
            stdout=log, stderr=subprocess.STDOUT)

    received_before = rx_bytes(controller_host, links[1])
    try:
        start(controller_host, 'controller')
        start(controller_host, 'reference')
        start(plant_host, 'recorder')
        start(plant_host, 'plant')
        assert processes['plant'].wait(timeout=600) == 0, (tmp_path / 'plant.log').read_text()
    finally:
        for node in ('recorder', 'controller', 'reference', 'plant'):
            if processes.get(node) and processes[node].poll() is None:
                processes[node].send_signal(signal.SIGINT)
        codes = {node: proc.wait(timeout=60) for node, proc in processes.items()}
    assert codes == dict.fromkeys(processes, 0), codes
    # Every state crossed the veth: the controller's host received them.
    assert rx_bytes(controller_host, links[1]) - received_before > 1000 * 100
    states = {}
    for message in bag.read_messages(record, ['/state']):
        ns, p, w = state_from_bytes(message.data)
        states[ns] = (p, w)
    offline = offline_states(config.load_scenario('upright', duration=DURATION))
    assert set(states) == set(offline)
    worst = max(max(np.abs(np.subtract(states[ns][0], p)).max(),
                    np.abs(np.subtract(states[ns][1], w)).max()) for ns, (p, w) in offline.items())
    assert worst < 1e-9
    expected = simulate(config.load_scenario('upright', duration=DURATION)).summary
    metrics = bag_metrics(record)
    for key in ('steps', 'settling_time_s', 'final_attitude_error', 'max_sliding_norm'):
        assert metrics[key] == (expected[key] if expected[key] is None else pytest.approx(
            expected[key], rel=1e-6, abs=1e-12)), key
