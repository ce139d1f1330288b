"""
How far the live view is behind the loop: `pendulum3d run --foxglove` (paced lockstep, rate 1).

Three processes: the run (its launcher serves Foxglove), a DDS probe that notes the wall time
each state of the loop arrives at (the loop's own sim time against the wall clock), and this
one, a plain WebSocket client of the Foxglove protocol subscribed to every channel, as a live
view would be (more than a layout shows). For each message the client receives it takes

- behind the loop: the loop's sim time at the wall time the client got the message (the
  newest state the probe held then) minus the message's log time;
- behind the server's clock: the newest time the server broadcast (/clock, every 10 ms) minus
  the log time (negative: the message is newer than the clock's last tick);

and prints p50, p99 and max per topic and over all, with the pace the run kept (sim time /
wall time, what the plant's pacing reported) and the CPU time the client itself took (it shares
the machine with the loop, as a browser would). A measurement, not a check: nothing is
asserted.

    .venv/bin/python -m benchmarks.speed.live_lag [--sim-seconds 30] [--rate 1] [--domain-id 150]
        [--json FILE]
"""

import argparse
import bisect
import json
import os
from pathlib import Path
import re
import resource
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time

from pendulum3d_ros.plumbing.topic_table import TOPICS

SUBPROTOCOL = 'foxglove.sdk.v1'


def probe(out: str) -> int:
    """Note (receive wall time ns, stamp ns) of every state until SIGINT; write them to `out`."""
    from pendulum3d_ros.ros import environment, msg_convert, topics
    from pendulum3d_ros.ros.polled_readers import take_waiting
    import rclpy
    from rclpy.node import Node

    environment.apply_to_this_process()
    rclpy.init()
    node = Node('live_lag_probe')
    # Taken in batches as the run monitor takes them: the DDS receive time is what counts.
    reader = topics.create_subscription(node, 'state', lambda msg: None, raw=True)
    seen = []
    try:
        while True:
            for msg, info in take_waiting(reader):
                seen.append((info['received_timestamp'], msg_convert.state_from_bytes(msg)[0]))
            time.sleep(0.005)
    except BaseException as error:   # the signal that ends it, whichever way rclpy raises it
        print(f'probe: {len(seen)} states, ended by {type(error).__name__}', file=sys.stderr)
    finally:
        Path(out).write_text(json.dumps(seen))
    return 0


def percentiles(values) -> dict:
    values = sorted(values)
    if not values:
        return {'n': 0}

    def at(f):
        return values[min(len(values) - 1, int(f * len(values)))]
    return {'n': len(values), 'p50_ms': at(0.5) * 1e3, 'p99_ms': at(0.99) * 1e3,
            'max_ms': values[-1] * 1e3}


def client(url: str, run: subprocess.Popen):
    """Subscribe to every channel; return [(wall ns, topic or None for time, log time ns)]."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    deadline = time.monotonic() + 120
    while True:
        if run.poll() is not None:
            raise SystemExit(f'the run ended with {run.returncode} before serving')
        try:
            ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=5)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise SystemExit(f'no Foxglove server at {url}')
            time.sleep(0.2)
    got = []
    with ws:
        channels = {}
        subscribed = {}
        try:
            while True:
                data = ws.recv(timeout=120)
                now = time.time_ns()
                if isinstance(data, str):
                    message = json.loads(data)
                    if message['op'] == 'advertise':
                        fresh = [c for c in message['channels'] if c['id'] not in channels]
                        channels.update({c['id']: c for c in fresh})
                        ids = {len(subscribed) + i: c for i, c in enumerate(fresh)}
                        subscribed.update({i: c['topic'] for i, c in ids.items()})
                        ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
                            {'id': i, 'channelId': c['id']} for i, c in ids.items()]}))
                elif data[0] == 1:
                    sub, log_time = struct.unpack_from('<IQ', data, 1)
                    got.append((now, subscribed[sub], log_time))
                elif data[0] == 2:
                    got.append((now, None, struct.unpack_from('<Q', data, 1)[0]))
        except ConnectionClosed:
            pass
    return got


def lags(got, states):
    """Return {topic: {'loop': [s], 'clock': [s]}} (see the module docstring)."""
    states.sort()
    walls = [w for w, _ in states]
    newest, best = [], -1
    for _, stamp in states:
        best = max(best, stamp)
        newest.append(best)
    out = {}
    clock = None
    for wall, topic, log_time in got:
        if topic is None:
            clock = log_time
            continue
        entry = out.setdefault(topic, {'loop': [], 'clock': []})
        i = bisect.bisect_right(walls, wall) - 1
        if i >= 0:
            entry['loop'].append((newest[i] - log_time) * 1e-9)
        if clock is not None:
            entry['clock'].append((clock - log_time) * 1e-9)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--sim-seconds', type=float, default=30.0)
    parser.add_argument('--rate', type=float, default=1.0)
    parser.add_argument('--domain-id', type=int, default=150)
    parser.add_argument('--json', help='write the figures to this file')
    parser.add_argument('--probe', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(env)
    if args.probe:
        return probe(args.probe)
    work = Path(tempfile.mkdtemp(prefix='live-lag-'))
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    load = os.getloadavg()[0]
    probe_proc = subprocess.Popen([sys.executable, '-m', __spec__.name, '--probe',
                                   str(work / 'probe.json'), '--domain-id', str(args.domain_id)],
                                  env=env)
    time.sleep(3.0)            # the probe discovered before the plant starts
    run = subprocess.Popen(
        [sys.executable, '-m', 'pendulum3d_ros.cli.main', 'run', '--duration',
         str(args.sim_seconds), '--foxglove', '--foxglove-port', str(port), '--rate',
         str(args.rate), '--logs', str(work / 'logs')],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        got = client(f'ws://127.0.0.1:{port}', run)
        output = run.communicate(timeout=120)[0]
    finally:
        if run.poll() is None:
            run.kill()
        probe_proc.send_signal(signal.SIGINT)
        probe_proc.wait(timeout=60)
    counts = {}
    for _, topic, _ in got:
        counts[topic] = counts.get(topic, 0) + 1
    missing = sorted({'/' + t.name.lstrip('/') for t in TOPICS} - set(counts))
    states = [tuple(x) for x in json.loads((work / 'probe.json').read_text())]
    result = lags(got, states)
    plant = (work / 'logs' / 'plant.log').read_text()
    paced = re.findall(r'final report: (\{.*\})', plant)
    paced = json.loads(paced[-1]).get('paced') if paced else None
    wall = re.search(r'steps, ([\d.]+) s wall\)', output)
    figures = {'rate': args.rate, 'sim_seconds': args.sim_seconds, 'load_average_start': load,
               'nproc': len(os.sched_getaffinity(0)),
               'wall_time_s': float(wall.group(1)) if wall else None, 'paced': paced,
               'topics': {}}
    print(f'pendulum3d run --foxglove --rate {args.rate:g}, {args.sim_seconds:g} s sim; load '
          f'average at start {load:.2f}; run exit {run.returncode}')
    figures['client_cpu_s'] = resource.getrusage(resource.RUSAGE_SELF).ru_utime + \
        resource.getrusage(resource.RUSAGE_SELF).ru_stime
    print(f'  wall time {figures["wall_time_s"]} s; pacing {paced}; the client got '
          f'{len(got)} messages, the probe {len(states)} states; the client took '
          f'{figures["client_cpu_s"]:.1f} s of CPU')
    if missing:
        print(f'  not received: {", ".join(missing)}')
    print(f'  {"topic":<22}{"n":>7}  behind the loop p50 / p99 / max [ms]   '
          'behind the server clock p50 / p99 / max [ms]')
    everything = {'loop': [], 'clock': []}
    for topic in sorted(result):
        entry = result[topic]
        everything['loop'] += entry['loop']
        everything['clock'] += entry['clock']
    for topic, entry in sorted(result.items()) + [('all', everything)]:
        loop, clock = percentiles(entry['loop']), percentiles(entry['clock'])
        figures['topics'][topic] = {'loop': loop, 'clock': clock}
        if not loop['n']:
            continue
        print(f'  {topic:<22}{loop["n"]:>7}  {loop["p50_ms"]:8.1f} {loop["p99_ms"]:8.1f} '
              f'{loop["max_ms"]:8.1f}                {clock.get("p50_ms", 0):8.1f} '
              f'{clock.get("p99_ms", 0):8.1f} {clock.get("max_ms", 0):8.1f}')
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
