"""
Bare two-process rclpy ping-pong: the ceiling for one lockstep step.

A pong process echoes every geometry_msgs/msg/Vector3Stamped it receives on `pingpong/ping`
back on `pingpong/pong`; the ping process (the caller) sends one message, waits for its echo
and sends the next from the subscription callback, for a warm-up and then N round trips.
Both sides use reliable QoS, keep-last depth 10, the default RMW (Fast DDS) and loopback
discovery. Each lockstep step needs at least one such round trip (plant -> controller ->
plant), so round trips per second bound the lockstep step rate.

How each process waits is chosen by `--executor` (both sides use the same):

- `single`: rclpy's SingleThreadedExecutor, `spin_once` in a loop (what most nodes do);
- `events`: rclpy.experimental.EventsExecutor (Jazzy's experimental C++ events executor);
- `nodes`: whatever executor the pendulum3d nodes spin with
  (`ros.node_process.executor.make_executor`), spun as they spin it;
- `waitset`: no executor, a bare rcl wait set and `take_message` through rclpy's internal
  `_rclpy` binding (a ceiling for what rclpy can do, not an API a node should rely on).

What travels is chosen by `--messages`: `vector` (the default above), or `loop`: the lockstep
loop's own types and QoS, a nav_msgs/Odometry "state" built as the plant builds it one way and
a geometry_msgs/WrenchStamped "torque" stamped like it back, both with `ros.qos.LOOP`; or
`raw`: the same two messages as serialized bytes (`publish(bytes)`, `raw=True` subscriptions,
the bytes from `ros.msg_convert.state_bytes` / `torque_bytes`), with no message objects at all.

Paced (`--rate HZ --seconds S`, `measure_paced`): the ping side sends ping k at the wall
deadline t0 + k / rate whatever came back, as the real-time plant publishes its states, and
waits for the next deadline as the plant does (`spin_once` with the time left as timeout).
Ping k is *on time* when its echo came before ping k + 1 went out (the plant's on-time torque:
there when the next step is taken), *late* when it came after, *missing* when it never came.
Raw bytes paced at 1 kHz are the physical limit of real time on the host: a loop with no
physics, no control and one reader per topic.

Usage: `python -m benchmarks.speed.pingpong --n 2000 [--executor all] [--messages loop]`, or
`--rate 1000 --seconds 60 --executor nodes --messages raw`. Another benchmark imports
`measure_round_trips(n, domain_id)` / `measure_paced(seconds, rate, domain_id)` and prints
their numbers beside its own.
"""

import argparse
import contextlib
import math
import os
import selectors
import statistics
import subprocess
import sys
import time

from geometry_msgs.msg import Vector3Stamped
import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy

PING_TOPIC = 'pingpong/ping'
PONG_TOPIC = 'pingpong/pong'
EXECUTORS = ('single', 'events', 'nodes', 'waitset')
MESSAGES = ('vector', 'loop', 'raw')
DEFAULT_DOMAIN_ID = 221
STARTUP_TIMEOUT = 20.0
TRIP_TIMEOUT = 5.0

# Reliable and keep-last 10, as the lockstep loop uses: no step may be lost.
QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE)


class BenchmarkError(RuntimeError):
    """The ping-pong could not start or a round trip did not come back."""


def _init_context(domain_id) -> Context:
    # A private context: the caller may have its own rclpy set up. DDS as the nodes have it.
    from pendulum3d_ros.ros.environment import apply_to_this_process
    apply_to_this_process()
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    return context


def _make_executor(kind: str, context: Context):
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == 'nodes':
        from pendulum3d_ros.ros.node_process.executor import make_executor

        return make_executor(context)
    raise ValueError(f'no executor for {kind!r}')


class _Kind:
    """Message types, QoS, and how a ping is built, answered and recognised."""

    def __init__(self, messages: str):
        if messages not in MESSAGES:
            raise ValueError(f'messages must be one of {MESSAGES}, not {messages!r}')
        self.loop = messages in ('loop', 'raw')
        self.raw = messages == 'raw'
        if self.loop:
            from geometry_msgs.msg import WrenchStamped
            from nav_msgs.msg import Odometry
            from pendulum3d_ros.ros import msg_convert, qos

            self.convert = msg_convert
            self.ping_type, self.pong_type, self.qos = Odometry, WrenchStamped, qos.LOOP
            self.ping_topic, self.pong_topic = 'pingpong/state', 'pingpong/torque'
        else:
            self.ping_type = self.pong_type = Vector3Stamped
            self.qos = QOS
            self.ping_topic, self.pong_topic = PING_TOPIC, PONG_TOPIC

    def ping(self, k: int):
        """Return ping number `k` (a state stamped k ms, as the plant builds it)."""
        if self.raw:
            return self.convert.state_bytes(k * 1_000_000, (0.1, 0.2, 0.3), (0.0, 0.0, 0.0))
        if self.loop:
            return self.convert.state_to_msg(k * 1_000_000, (0.1, 0.2, 0.3), (0.0, 0.0, 0.0))
        message = Vector3Stamped()
        message.vector.x = float(k)
        return message

    def answer(self, ping):
        """Return the echo of `ping` (a torque with the state's stamp, as the controller)."""
        if self.raw:
            ns = self.convert.state_from_bytes(ping)[0]
            return self.convert.torque_bytes(ns, (1.0, 2.0, 3.0))
        if self.loop:
            ns = self.convert.stamp_to_ns(ping.header.stamp)
            return self.convert.torque_msg(ns, (1.0, 2.0, 3.0))
        return ping

    def number(self, pong) -> int:
        if self.raw:
            return self.convert.torque_from_bytes(pong)[0] // 1_000_000
        if self.loop:
            return self.convert.stamp_to_ns(pong.header.stamp) // 1_000_000
        return int(pong.vector.x)


def _wait_matched(publisher, subscription, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while publisher.get_subscription_count() < 1 or subscription.get_publisher_count() < 1:
        if time.monotonic() > deadline:
            raise BenchmarkError('ping and pong did not discover each other')
        time.sleep(0.01)


class _WaitSetTaker:
    """Waits on one subscription with a bare rcl wait set and takes its messages."""

    def __init__(self, subscription, context: Context):
        self._subscription = subscription
        self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)

    def take(self, timeout: float):
        """
        Return the next message, or None after `timeout` seconds.

        :param timeout: Seconds to wait.
        """
        handle = self._subscription.handle
        message = handle.take_message(self._subscription.msg_type, False)
        if message is None:
            self._wait_set.clear_entities()
            self._wait_set.add_subscription(handle)
            self._wait_set.wait(int(timeout * 1e9))
            message = handle.take_message(self._subscription.msg_type, False)
        return None if message is None else message[0]


def run_pong(domain_id, executor: str, messages: str = 'vector') -> None:
    """Echo pings until terminated; print `ready` once matched both ways."""
    kind = _Kind(messages)
    context = _init_context(domain_id)
    node = rclpy.create_node('pingpong_pong', context=context, enable_rosout=False,
                             start_parameter_services=False)
    publisher = node.create_publisher(kind.pong_type, kind.pong_topic, kind.qos)
    subscription = node.create_subscription(
        kind.ping_type, kind.ping_topic, lambda ping: publisher.publish(kind.answer(ping)),
        kind.qos, raw=kind.raw)
    spinner = None
    if executor != 'waitset':
        # Added before any ping can arrive (the events executor misses earlier ones).
        spinner = _make_executor(executor, context)
        spinner.add_node(node)
    try:
        _wait_matched(publisher, subscription, STARTUP_TIMEOUT)
        print('ready', flush=True)
        if spinner is not None:
            # spin_once in a loop, not spin(): rclpy 7.1.6's EventsExecutor.spin() runs no callback
            # (node_process.executor.make_executor), and the loop costs the single executor
            # nothing.
            while context.ok():
                spinner.spin_once(timeout_sec=1.0)
        else:
            taker = _WaitSetTaker(subscription, context)
            while context.ok():
                message = taker.take(1.0)
                if message is not None:
                    publisher.publish(kind.answer(message))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        context.try_shutdown()


def _start_pong(domain_id: int, executor: str, messages: str) -> subprocess.Popen:
    from pendulum3d_ros.ros.environment import ros_environment

    process = subprocess.Popen(
        [sys.executable, '-m', __spec__.name, '--role', 'pong',
         '--domain-id', str(domain_id), '--executor', executor, '--messages', messages],
        stdout=subprocess.PIPE, text=True, env=ros_environment(domain_id))
    with selectors.DefaultSelector() as selector:
        selector.register(process.stdout, selectors.EVENT_READ)
        ready = selector.select(STARTUP_TIMEOUT) and process.stdout.readline().strip() == 'ready'
    if not ready:
        process.kill()
        process.wait()
        raise BenchmarkError(f'pong process did not get ready within {STARTUP_TIMEOUT} s')
    return process


class _Ping:
    """The ping side: sends the next ping from the callback that receives the last echo."""

    def __init__(self, node, total: int, kind: _Kind):
        self.kind = kind
        self.publisher = node.create_publisher(kind.ping_type, kind.ping_topic, kind.qos)
        self.subscription = node.create_subscription(
            kind.pong_type, kind.pong_topic, self.on_pong, kind.qos, raw=kind.raw)
        self.total = total
        self.latencies_ns = []
        self.sent_ns = 0

    def send(self) -> None:
        self.sent_ns = time.perf_counter_ns()          # building the ping counts, as in a step
        self.publisher.publish(self.kind.ping(len(self.latencies_ns)))

    def on_pong(self, message) -> None:
        received_ns = time.perf_counter_ns()
        if self.kind.number(message) != len(self.latencies_ns):
            raise BenchmarkError(
                f'echo {self.kind.number(message)} out of order at {len(self.latencies_ns)}')
        self.latencies_ns.append(received_ns - self.sent_ns)
        if not self.done:
            self.send()

    @property
    def done(self) -> bool:
        return len(self.latencies_ns) >= self.total


def _run_ping(ping: _Ping, executor: str, context: Context, node) -> None:
    ping.send()
    if executor == 'waitset':
        taker = _WaitSetTaker(ping.subscription, context)
        while not ping.done:
            message = taker.take(TRIP_TIMEOUT)
            if message is None:
                raise BenchmarkError(f'no echo within {TRIP_TIMEOUT} s')
            ping.on_pong(message)
        return
    spinner = _make_executor(executor, context)
    spinner.add_node(node)
    try:
        received, last_progress = 0, time.monotonic()
        while not ping.done:
            spinner.spin_once(timeout_sec=TRIP_TIMEOUT)
            if len(ping.latencies_ns) > received:
                received, last_progress = len(ping.latencies_ns), time.monotonic()
            elif time.monotonic() - last_progress > TRIP_TIMEOUT:
                raise BenchmarkError(f'no echo within {TRIP_TIMEOUT} s')
    finally:
        spinner.shutdown()


@contextlib.contextmanager
def _session(domain_id, executor: str, messages: str, make_ping, name: str):
    """
    Yield (ping, context, node, domain_id): our side, and a pong process matched both ways.

    `make_ping(node, kind)` builds our side. Pong says `ready` once its writer sees our reader
    and its reader our writer; with ours matched as well, no ping or echo can be sent before
    its reader is known. Context and pong are ended however the block ends.
    """
    kind = _Kind(messages)
    if domain_id is None:
        domain_id = int(os.environ.get('ROS_DOMAIN_ID') or DEFAULT_DOMAIN_ID)
    context = _init_context(domain_id)
    pong = None
    try:
        node = rclpy.create_node(f'{name}_{os.getpid()}', context=context,
                                 enable_rosout=False, start_parameter_services=False)
        ping = make_ping(node, kind)
        pong = _start_pong(domain_id, executor, messages)
        _wait_matched(ping.publisher, ping.subscription, STARTUP_TIMEOUT)
        yield ping, context, node, domain_id
        node.destroy_node()
    finally:
        context.try_shutdown()
        if pong is not None:
            pong.terminate()
            pong.wait(timeout=STARTUP_TIMEOUT)


class _PacedPing:
    """The ping side paced on the wall clock: sends at deadlines, notes when each echo came."""

    def __init__(self, node, kind: _Kind):
        self.kind = kind
        self.publisher = node.create_publisher(kind.ping_type, kind.ping_topic, kind.qos)
        self.subscription = node.create_subscription(
            kind.pong_type, kind.pong_topic, self.on_pong, kind.qos, raw=kind.raw)
        self.sent_ns = []
        self.received_ns = {}

    def send(self) -> None:
        self.sent_ns.append(time.perf_counter_ns())
        self.publisher.publish(self.kind.ping(len(self.sent_ns) - 1))

    def on_pong(self, message) -> None:
        self.received_ns.setdefault(self.kind.number(message), time.perf_counter_ns())


def measure_paced(seconds: float, rate: float = 1000.0, domain_id=None, warmup: float = 1.0,
                  executor: str = 'nodes', messages: str = 'raw') -> dict:
    """
    Ping at `rate` on the wall clock for `seconds` in a fresh pong process; return the counts.

    :param warmup: Seconds paced first and not counted.
    :return: dict with rate, seconds, pings, on_time, late, missing, on_time_fraction,
        latency_p50_ms, latency_p99_ms (math.inf: more than 1 % never came back).
    """
    if not (rate > 0 and seconds > 0 and warmup >= 0):
        raise ValueError(f'need rate > 0, seconds > 0, warmup >= 0; got {rate}, {seconds}, '
                         f'{warmup}')
    period_ns = round(1e9 / rate)
    first, total = round(warmup * rate), round((warmup + seconds) * rate)
    with _session(domain_id, executor, messages, _PacedPing, 'pingpong_paced') as (
            ping, context, node, _):
        spinner = _make_executor(executor, context)
        spinner.add_node(node)
        deadline = time.perf_counter_ns()
        for _ in range(total + 1):       # the last ping only closes the window of the one before
            while (wait := deadline - time.perf_counter_ns()) > 0:
                spinner.spin_once(timeout_sec=wait * 1e-9)
            ping.send()
            deadline += period_ns
        grace = time.monotonic() + 0.5   # late echoes still count as late, not missing
        while time.monotonic() < grace:
            spinner.spin_once(timeout_sec=0.05)
        spinner.shutdown()
    sent, received = ping.sent_ns, ping.received_ns
    latencies, counts = [], {'on_time': 0, 'late': 0, 'missing': 0}
    for k in range(first, total):
        came = received.get(k)
        latencies.append(math.inf if came is None else (came - sent[k]) / 1e6)
        counts['missing' if came is None else 'on_time' if came < sent[k + 1] else 'late'] += 1
    latencies.sort()
    return {'rate': rate, 'seconds': seconds, 'executor': executor, 'messages': messages,
            'pings': total - first, **counts,
            'on_time_fraction': counts['on_time'] / (total - first),
            'latency_p50_ms': _percentile(latencies, 0.5),
            'latency_p99_ms': _percentile(latencies, 0.99)}


def format_paced(result: dict) -> str:
    """Return one line for a `measure_paced` result."""
    return (f"paced ping-pong [{result['executor']}, {result['messages']}] at "
            f"{result['rate']:g} Hz, {result['seconds']:g} s: on time "
            f"{result['on_time_fraction']:.2%} ({result['on_time']} of {result['pings']}), late "
            f"{result['late']}, missing {result['missing']}; latency p50 "
            f"{result['latency_p50_ms']:.3f} ms, p99 {result['latency_p99_ms']:.3f} ms")


def _percentile(sorted_values, fraction: float):
    # Nearest rank: the smallest value with at least `fraction` of the values at or below it.
    return sorted_values[max(math.ceil(fraction * len(sorted_values)) - 1, 0)]


def measure_round_trips(n: int = 2000, domain_id=None, warmup: int = 200,
                        executor: str = 'single', messages: str = 'vector') -> dict:
    """
    Run the ping-pong in a fresh pong process and return its numbers.

    :param n: Round trips measured, after `warmup` unmeasured ones.
    :param domain_id: ROS domain for both processes (default: ROS_DOMAIN_ID, else 221).
    :param warmup: Round trips sent first and not counted.
    :param executor: How both sides wait: 'single', 'events', 'nodes' or 'waitset' (module
        docstring).
    :param messages: What travels: 'vector' or 'loop' (module docstring).
    :return: dict with n, executor, messages, domain_id, elapsed_s, round_trips_per_s,
        median_ms, p99_ms, mean_ms, min_ms, max_ms.
    """
    if executor not in EXECUTORS:
        raise ValueError(f'executor must be one of {EXECUTORS}, not {executor!r}')
    if n < 1 or warmup < 0:
        raise ValueError(f'need n >= 1 and warmup >= 0, got n={n}, warmup={warmup}')
    with _session(domain_id, executor, messages,
                  lambda node, kind: _Ping(node, warmup + n, kind), 'pingpong_ping') as (
            ping, context, node, domain_id):
        started = time.perf_counter()
        _run_ping(ping, executor, context, node)
        # Trips are strictly sequential: the measured ones took the sum of their latencies.
        latencies_ms = sorted(t / 1e6 for t in ping.latencies_ns[warmup:])
        elapsed = time.perf_counter() - started
    measured_s = sum(latencies_ms) / 1e3
    return {
        'n': n,
        'executor': executor,
        'messages': messages,
        'domain_id': domain_id,
        'elapsed_s': elapsed,
        'round_trips_per_s': n / measured_s,
        'median_ms': statistics.median(latencies_ms),
        'p99_ms': _percentile(latencies_ms, 0.99),
        'mean_ms': statistics.fmean(latencies_ms),
        'min_ms': latencies_ms[0],
        'max_ms': latencies_ms[-1],
    }


def format_result(result: dict) -> str:
    """Return one line for a `measure_round_trips` result."""
    return (f"ping-pong [{result['executor']:>7}, {result.get('messages', 'vector')}] "
            f"n={result['n']}: "
            f"{result['round_trips_per_s']:7.0f} round trips/s, "
            f"median {result['median_ms']:.3f} ms, p99 {result['p99_ms']:.3f} ms, "
            f"max {result['max_ms']:.3f} ms")


def main(argv=None) -> int:
    """Run the ping side (or, with --role pong, the echo side) and print the numbers."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--n', type=int, default=2000, help='measured round trips')
    parser.add_argument('--warmup', type=int, default=200, help='unmeasured round trips first')
    parser.add_argument('--domain-id', type=int, default=None, help='ROS domain')
    parser.add_argument(
        '--executor', choices=EXECUTORS + ('all',), default='all',
        help='how both processes wait for messages (default %(default)s)')
    parser.add_argument('--repeat', type=int, default=1, help='runs per executor')
    parser.add_argument('--messages', choices=MESSAGES, default='vector',
                        help='what travels (default %(default)s; loop: the lockstep types)')
    parser.add_argument('--rate', type=float, default=None, metavar='HZ',
                        help='paced: ping on the wall clock at HZ (module docstring)')
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='paced: seconds measured (default %(default)s)')
    parser.add_argument('--role', choices=('ping', 'pong'), default='ping', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == 'pong':
        run_pong(args.domain_id, args.executor, args.messages)
        return 0
    if args.rate is not None:
        if args.executor in ('all', 'waitset'):
            parser.error('paced: give --executor single, events or nodes')
        for _ in range(args.repeat):
            print(format_paced(measure_paced(args.seconds, args.rate, args.domain_id,
                                             executor=args.executor, messages=args.messages)),
                  flush=True)
        return 0
    kinds = EXECUTORS if args.executor == 'all' else (args.executor,)
    results = {kind: [] for kind in kinds}
    for _ in range(args.repeat):
        for kind in kinds:
            results[kind].append(
                measure_round_trips(args.n, args.domain_id, args.warmup, kind, args.messages))
            print(format_result(results[kind][-1]), flush=True)
    if args.repeat > 1:
        for kind, runs in results.items():
            rates = sorted(r['round_trips_per_s'] for r in runs)
            medians = sorted(r['median_ms'] for r in runs)
            print(f'{kind:>7} over {args.repeat} runs: {statistics.median(rates):.0f} '
                  f'round trips/s (range {rates[0]:.0f}-{rates[-1]:.0f}), '
                  f'median latency {statistics.median(medians):.3f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
