"""
`pendulum3d run --foxglove` against a plain WebSocket client of the Foxglove protocol.

The client (the `websockets` package, not the SDK; subprotocol `SUBPROTOCOL`) reads the server
info and the advertised channels, subscribes to every one, and decodes what comes with rclpy's
deserializer. The values are checked against independent truth: the states and torques against
the offline simulator (a lockstep run, paced at rate 1 as `--foxglove` runs by default, equals
it bit for bit), the viz node's transform and rod
against scipy's rotation (of r_cm) from the offline attitude at the same stamp, its torque
arrow against the offline torque of a recent plot step, the broadcast
time against the /clock period.
"""

import json
import os
import socket
import struct
import subprocess
import sys
import time

from geometry_msgs.msg import TransformStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from pendulum3d_ros.bag.schema import message_definition
from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.plumbing.scene import TORQUE_SCALE
from pendulum3d_ros.plumbing.topic_table import TOPICS
import pytest
from rclpy.serialization import deserialize_message
from scipy.spatial.transform import Rotation
from visualization_msgs.msg import MarkerArray
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect
import yaml

# foxglove-sdk 0.30 speaks the WebSocket protocol under this name (the older servers'
# foxglove.websocket.v1 is refused: "Missing expected sec-websocket-protocol header").
SUBPROTOCOL = 'foxglove.sdk.v1'
DURATION = 3.0
R_CM = (0.0, 0.0, 0.22)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _connect(url: str, run: subprocess.Popen, timeout: float = 60.0):
    deadline = time.monotonic() + timeout
    while True:
        assert run.poll() is None, f'pendulum3d run ended with {run.returncode} before serving'
        try:
            return connect(url, subprotocols=[SUBPROTOCOL, 'foxglove.websocket.v1'],
                           open_timeout=5)
        except OSError:
            assert time.monotonic() < deadline, f'no Foxglove server at {url}'
            time.sleep(0.2)


def test_live_topics_reach_a_websocket_client(domain_id, tmp_path):
    port = _free_port()
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    run = subprocess.Popen(
        [sys.executable, '-m', 'pendulum3d_ros.cli.main', 'run', '--duration', str(DURATION),
         '--foxglove', '--foxglove-port', str(port), '--logs', str(tmp_path / 'logs')],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    channels, received, times = {}, {}, []
    try:
        with _connect(f'ws://127.0.0.1:{port}', run) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            info = json.loads(ws.recv(timeout=10))
            assert info['op'] == 'serverInfo' and 'time' in info['capabilities'], info
            expected = {'/' + t.name.lstrip('/'): t.type_name for t in TOPICS}
            while set(channels) != set(expected):
                message = json.loads(ws.recv(timeout=10))
                if message['op'] == 'advertise':
                    channels.update({c['topic']: c for c in message['channels']})
            for topic, type_name in expected.items():
                channel = channels[topic]
                assert (channel['encoding'], channel['schemaEncoding'],
                        channel['schemaName']) == ('cdr', 'ros2msg', type_name)
                assert channel['schema'] == message_definition(type_name), topic
            by_id = dict(enumerate(sorted(channels)))
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': i, 'channelId': channels[topic]['id']} for i, topic in by_id.items()]}))
            try:
                while True:
                    data = ws.recv(timeout=60)
                    if isinstance(data, str):
                        continue
                    if data[0] == 1:
                        sub, log_time = struct.unpack_from('<IQ', data, 1)
                        received.setdefault(by_id[sub], []).append((log_time, data[13:]))
                    elif data[0] == 2:
                        times.append(struct.unpack_from('<Q', data, 1)[0])
            except ConnectionClosed:
                pass
        output = run.communicate(timeout=60)[0]
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, output
    assert f'ws://127.0.0.1:{port}' in output
    # --foxglove alone runs paced lockstep at rate 1: the offline loop (below), watched live.
    assert 'paced            at most 1 x wall time' in output, output
    plant = yaml.safe_load((tmp_path / 'logs' / 'overrides.yaml').read_text())['plant']
    assert plant['ros__parameters']['mode'] == 'lockstep'
    assert plant['ros__parameters']['rate'] == 1.0
    # The bridge is a listener: the loop runs at most 0.1 s of sim time ahead of it.
    assert plant['ros__parameters']['listener_window'] == 100
    # The viz draws at normal scheduling for a paced live view: the 3D view keeps up.
    viz = yaml.safe_load((tmp_path / 'logs' / 'overrides.yaml').read_text())['viz']
    assert viz['ros__parameters']['background'] is False
    assert 'SCHED_IDLE' not in (tmp_path / 'logs' / 'viz.log').read_text()

    offline = simulate(load_scenario('upright', duration=DURATION)).series
    states = 0
    for log_time, payload in received['/state']:
        msg = deserialize_message(payload, Odometry)
        k = round(log_time / 1e6)
        assert log_time == k * 1_000_000
        w = msg.twist.twist.angular
        assert (w.x, w.y, w.z) == tuple(offline.w[k]), k
        states += 1
    # The server drops the oldest of a slow client's backlog: most, not all, arrive.
    assert states > 1000, f'{states} states received'
    torques = 0
    for log_time, payload in received['/torque']:
        msg = deserialize_message(payload, WrenchStamped)
        u = msg.wrench.torque
        assert (u.x, u.y, u.z) == tuple(offline.u[round(log_time / 1e6)])
        torques += 1
    assert torques > 1000
    assert times and times == sorted(times) and all(t % 10_000_000 == 0 for t in times)

    shown = []
    for (_, payload), (log_time, body) in zip(received['/viz/markers'], received['/viz/body']):
        k = round(log_time / 1e6)
        rod = deserialize_message(payload, MarkerArray).markers[1]
        transform = deserialize_message(body, TransformStamped)
        assert rod.header.stamp == transform.header.stamp    # the same scene
        attitude = Rotation.from_mrp(offline.p[k])
        r = transform.transform.rotation
        assert abs(float(np.dot((r.x, r.y, r.z, r.w), attitude.as_quat()))) == pytest.approx(1)
        end = rod.points[1]
        assert (end.x, end.y, end.z) == pytest.approx(tuple(attitude.apply(R_CM)), abs=1e-12)
        # The arrow: the torque the plant applied at a plot step (every 10) at most 0.1 s back.
        start, tip = deserialize_message(payload, MarkerArray).markers[7].points
        arrow = np.subtract((tip.x, tip.y, tip.z), (start.x, start.y, start.z))
        applied = [attitude.apply(offline.u[j]) * TORQUE_SCALE * np.linalg.norm(R_CM)
                   for j in range(k - k % 10, max(k - 100, -1), -10)]
        if k < 100:     # until the first applied torque reaches the viz it draws none
            applied.append(np.zeros(3))
        assert min(np.abs(arrow - a).max() for a in applied) < 1e-12, k
        shown.append(k)
    # Under SCHED_IDLE (as fast as possible lockstep leaves little idle CPU) the viz draws only
    # some of the frames; paced at rate 1 and at normal scheduling, more. Enough of them, and
    # over most of the run, not only its start.
    assert len(shown) >= 20 and max(shown) - min(shown) >= 0.5 * DURATION * 1000, shown


def _run_waiting(port: int, tmp_path, domain_id, *wait):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id))
    return subprocess.Popen(
        [sys.executable, '-m', 'pendulum3d_ros.cli.main', 'run', '--duration', '1',
         '--no-viz', '--foxglove', '--foxglove-port', str(port), '--wait-for-viewer', *wait,
         '--logs', str(tmp_path / 'logs')],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _read_until(run: subprocess.Popen, text: str) -> list:
    lines = []
    while not lines or text not in lines[-1]:
        line = run.stdout.readline()
        assert line, f'{text!r} never said:\n' + ''.join(lines)
        lines.append(line)
    return lines


def test_wait_for_viewer_starts_the_run_when_a_client_subscribes(domain_id, tmp_path):
    port = _free_port()
    run = _run_waiting(port, tmp_path, domain_id)
    try:
        said = _read_until(run, 'waiting for a viewer to subscribe')
        assert f'at ws://127.0.0.1:{port}: the run starts then' in said[-1], said
        # Not a node started while nobody watches (a node's log appears as it starts).
        assert sorted(p.name for p in (tmp_path / 'logs').glob('*.log')) == []
        with _connect(f'ws://127.0.0.1:{port}', run) as ws:
            channels = {}
            while '/state' not in channels:
                message = ws.recv(timeout=10)
                if isinstance(message, str) and json.loads(message)['op'] == 'advertise':
                    channels.update({c['topic']: c['id']
                                     for c in json.loads(message)['channels']})
            ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                {'id': 0, 'channelId': channels['/state']}]}))
            stamps = []
            try:
                while True:
                    data = ws.recv(timeout=60)
                    if isinstance(data, bytes) and data[0] == 1:
                        stamps.append(struct.unpack_from('<IQ', data, 1)[1])
            except ConnectionClosed:
                pass
        output = ''.join(said) + run.communicate(timeout=60)[0]
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, output
    assert 'pendulum3d run: a viewer has subscribed: starting the run' in output
    # The viewer saw the run from its first state on: every step of the second, in order.
    # (The first state may come more than once: the plant re-sends it until its torque.)
    assert stamps[0] == 0 and stamps == sorted(stamps), stamps[:10]
    assert sorted(set(stamps))[:3] == [0, 1_000_000, 2_000_000], stamps[:10]
    assert len(stamps) >= 1000


def test_wait_for_viewer_for_seconds_starts_without_one_and_needs_foxglove(domain_id,
                                                                           tmp_path):
    run = _run_waiting(_free_port(), tmp_path, domain_id, '0.5')
    try:
        output = ''.join(_read_until(run, '(at most 0.5 s)')) + run.communicate(timeout=120)[0]
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0, output
    assert 'pendulum3d run: no viewer after 0.5 s: starting the run' in output
    refused = subprocess.run(
        [sys.executable, '-m', 'pendulum3d_ros.cli.main', 'run', '--wait-for-viewer'],
        capture_output=True, text=True, env=dict(os.environ, ROS_DOMAIN_ID=str(domain_id)))
    assert refused.returncode == 2
    assert refused.stderr.strip().endswith(
        'wait_for_viewer needs the live server (foxglove_port, --foxglove)'), refused.stderr
