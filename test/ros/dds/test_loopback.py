"""
DDS stays on this host: every socket of every process of a running set is bound to 127.0.0.1.

The addresses come from the kernel (/proc/PID/net/{udp,tcp} joined with /proc/PID/fd), not
from DDS. A process with the rmw's own LOCALHOST settings (no package profile, as a stock
`ros2 topic echo` would have) is the control: it talks with the set, and its sockets show
what the package's profile prevents.
"""

import os
from pathlib import Path
import signal
import socket
import struct
import subprocess
import sys
import time

from helpers.processes import finish, node_pid, pendulum3d, wait_for_log
from pendulum3d_ros.ros.environment import executable, LOOPBACK_PROFILE, ros_environment


NODES = ('plant', 'controller', 'reference', 'recorder', 'viz')

# The rmw's own LOCALHOST mode, as any ROS tool has it: hears one state of the set.
STOCK_LISTENER = """
import sys
import rclpy
from nav_msgs.msg import Odometry
rclpy.init()
node = rclpy.create_node('stock_listener')
got = []
node.create_subscription(Odometry, 'state', got.append, 10)
while not got:
    rclpy.spin_once(node, timeout_sec=0.1)
print('heard', got[0].header.stamp.sec, flush=True)
sys.stdin.read()
"""


def _address(hex_address: str):
    host, port = hex_address.split(':')
    if len(host) == 8:
        ip = socket.inet_ntop(socket.AF_INET, struct.pack('<I', int(host, 16)))
    else:
        words = struct.pack('<4I', *(int(host[i:i + 8], 16) for i in range(0, 32, 8)))
        ip = socket.inet_ntop(socket.AF_INET6, words)
    return ip, int(port, 16)


def bound_addresses(pid: int):
    """Return [(protocol, ip, port)] of every IP socket process `pid` holds, from /proc."""
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith('socket:['):
            inodes.add(target[8:-1])
    found = []
    for protocol in ('udp', 'udp6', 'tcp', 'tcp6'):
        lines = Path(f'/proc/{pid}/net/{protocol}').read_text().splitlines()[1:]
        for fields in (line.split() for line in lines):
            if fields[9] in inodes:
                found.append((protocol, *_address(fields[1])))
    return found


def off_loopback(addresses):
    return [a for a in addresses if a[1] not in ('127.0.0.1', '::1')]


def test_every_socket_of_a_running_set_is_on_loopback(tmp_path, domain_id):
    env = ros_environment(domain_id)
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(LOOPBACK_PROFILE)
    logs = tmp_path / 'logs'
    run = pendulum3d('run', '--duration', '0', '--logs', str(logs), '--record',
                     str(tmp_path / 'bag'), env=env)
    stock = None
    try:
        wait_for_log(logs / 'plant.log', 'starting')
        stock_env = {k: v for k, v in env.items() if k != 'FASTRTPS_DEFAULT_PROFILES_FILE'}
        stock_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        stock = subprocess.Popen([sys.executable, '-c', STOCK_LISTENER], env=stock_env,
                                 stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert stock.stdout.readline().startswith('heard'), 'the set is not reachable'
        processes = {'pendulum3d run': run.pid,
                     **{node: node_pid(logs, node) for node in NODES}}
        for name, pid in processes.items():
            addresses = bound_addresses(pid)
            assert addresses, f'{name} holds no socket: the check would see nothing'
            assert off_loopback(addresses) == [], f'{name} listens off loopback'
        # The rmw's LOCALHOST mode alone binds 0.0.0.0 and the host's other addresses.
        assert off_loopback(bound_addresses(stock.pid)), 'the control shows nothing'
    finally:
        if stock is not None:
            stock.stdin.close()
            stock.wait(timeout=30)
        run.send_signal(signal.SIGINT)
        code, out, err = finish(run)
    # A recorder starved while the sockets are read may lose messages: counted, named, exit 1.
    assert code == 0 or (code == 1 and 'the recorder lost' in err), err


def test_the_profile_is_applied_by_every_entry_point():
    base = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
    env = ros_environment(base=base)
    assert (env['FASTRTPS_DEFAULT_PROFILES_FILE'], env['ROS_AUTOMATIC_DISCOVERY_RANGE']) == (
        str(LOOPBACK_PROFILE), 'SYSTEM_DEFAULT')
    assert ros_environment(base=env) == env           # a node started by `pendulum3d run`
    assert ros_environment(base={})['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(LOOPBACK_PROFILE)
    # This test process too (conftest), and a node run by hand (node_process) or by launch.
    assert os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(LOOPBACK_PROFILE)
    # Left alone: the multi-host opt-out, a profile of the user's own, another rmw.
    for other in ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
                  {**base, 'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/my_profile.xml'},
                  {**base, 'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}):
        env = ros_environment(base=other)
        assert env.get('FASTRTPS_DEFAULT_PROFILES_FILE') == other.get(
            'FASTRTPS_DEFAULT_PROFILES_FILE') and env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == \
            other['ROS_AUTOMATIC_DISCOVERY_RANGE'], other


def test_a_node_started_by_hand_applies_the_profile(tmp_path, domain_id):
    """`ros2 run pendulum3d_ros reference` with only LOCALHOST set: its sockets too."""
    env = {k: v for k, v in ros_environment(domain_id).items()
           if k != 'FASTRTPS_DEFAULT_PROFILES_FILE'}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    node = subprocess.Popen([str(executable('reference'))], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 60
        while not [a for a in bound_addresses(node.pid) if a[0] == 'udp']:
            assert node.poll() is None and time.monotonic() < deadline, node.stdout.read()
            time.sleep(0.2)
        time.sleep(1.0)
        addresses = bound_addresses(node.pid)
        assert off_loopback(addresses) == [], addresses
    finally:
        node.send_signal(signal.SIGINT)
        node.communicate(timeout=30)


def test_stale_shared_memory_of_ended_processes_is_removed(tmp_path):
    """A segment whose lock nobody holds goes (with lock and mutex); a held one stays."""
    from pendulum3d_ros.ros.environment import remove_stale_shared_memory

    for name in ('fastrtps_00000000000000aa', 'fastrtps_00000000000000bb', 'fastrtps_port7411'):
        for suffix in ('', '_el'):
            (tmp_path / (name + suffix)).write_bytes(b'')
    (tmp_path / 'sem.fastrtps_port7411_mutex').write_bytes(b'')
    (tmp_path / 'other_el').write_bytes(b'')            # not Fast DDS's
    # A live owner: another process holds the lock (flock locks belong to open files).
    holder = subprocess.Popen(
        [sys.executable, '-c', 'import fcntl, sys; f = open(sys.argv[1], "ab"); '
         'fcntl.flock(f, fcntl.LOCK_EX); print("locked", flush=True); sys.stdin.read()',
         str(tmp_path / 'fastrtps_00000000000000bb_el')],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == 'locked\n'
        assert remove_stale_shared_memory(tmp_path) == 5
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        'fastrtps_00000000000000bb', 'fastrtps_00000000000000bb_el', 'other_el']
