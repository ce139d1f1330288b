"""
Playing a bag back into ROS, as ``ros2 bag play`` does, on the pip path too.

Every recorded topic (or those asked for, remapped as asked) gets a publisher of its recorded
type, with QoS from the offers the bag recorded (`playback_qos`), and its messages are
published as they are stored (CDR bytes, no decoding) in log-time order, every file of a split
bag as one (`bag.read_messages`), bags of other writers alike. A topic whose type is not
installed here cannot be published (rclpy needs its type support): it is left out and said.
DDS pads a serialized message to a multiple of 4 bytes, so a message a writer stored unpadded
(rosbag2's Go-written fixtures do) arrives with up to three zero bytes more; what DDS delivers
and a recorder stores, it plays as it was.

Pace: each message is due at an absolute wall deadline, ``t0 + (log_time - first) / rate``
(`bag.playback_clock.Pace`); the player sleeps towards it (``time.sleep`` for all but the last
`SPIN_NS`, which it spins, since a sleep overshoots: doc/bag-workflow.md) and publishes at once
every message whose deadline has passed, so a late message makes none after it later. A thread
reads the messages ahead (`Prefetch`, up to 64 MiB before the clock starts), so that reading a
chunk makes no message late. How late each message went out is kept
(`bag.playback_clock.Lateness`); at rates above 1 the report gives the rate achieved (bag time
played over wall time), which is what the machine could do.

``clock_hz`` publishes /clock at that wall rate with the bag's time (frozen while paused, never
past the next message's log time), so that nodes with ``use_sim_time`` follow the playback; the
recorded /clock, if any, is then left out. Space pauses and resumes when stdin is a terminal
(`Keyboard`, a thread reading it in cbreak mode; the main loop applies the toggles). SIGINT and
SIGTERM end the playback between two messages; the summary is of what was played. On a busy machine
the pace is only as good as the CPU the player gets: ``realtime_priority`` runs it under SCHED_FIFO
(`node_process.scheduling.run_at_realtime_priority`), as the loop's nodes can.

At the end the player waits (up to ``ack_timeout``) until every reliable subscriber has
acknowledged what was published, so that the last messages reach a recorder before the
publishers go.
"""

import collections
from dataclasses import dataclass
from dataclasses import field
import gc
import itertools
import math
import os
import queue
import select
import signal
import sys
import threading
import time
from typing import Dict, List, Optional

from pendulum3d_ros import bag
from pendulum3d_ros.bag.convert import full_name, window
from pendulum3d_ros.bag.playback_clock import Lateness, Pace
from pendulum3d_ros.core.exceptions import BagError, ParameterError
from pendulum3d_ros.ros import environment, qos
from pendulum3d_ros.ros.msg_convert import clock_bytes, message_class
from pendulum3d_ros.ros.node_process.scheduling import run_at_realtime_priority
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import InvalidTopicNameException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_topic_name import validate_topic_name

NODE_NAME = 'pendulum3d_player'
#: [ns] before a deadline where sleeping stops and spinning starts.
SPIN_NS = 300_000
#: [ns] the longest sleep between two looks at a signal, a key or the clock.
MAX_SLEEP_NS = 50_000_000
#: History depth of a topic whose offers give none (no offers recorded, keep all, depth 0):
#: rclcpp's default is 10, and a reliable reader that falls more than that behind a burst
#: (a bag's messages sharing a log time, a rate above what the reader takes) loses the rest.
DEFAULT_DEPTH = 1000
#: [s] waited at the end for reliable subscribers to acknowledge everything.
DEFAULT_ACK_TIMEOUT = 5.0
_CLOCK_TOPIC = '/clock'
_CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'


@dataclass
class PlayOptions:
    """What to play and how (the options of ``pendulum3d bag play``)."""

    rate: float = 1.0                    # math.inf: as fast as possible
    start_offset: float = 0.0            # [s] after the bag's first message
    playback_duration: Optional[float] = None     # [s] of bag time from the start offset
    loop: bool = False
    topics: Optional[List[str]] = None
    exclude_topics: List[str] = field(default_factory=list)
    remaps: List[str] = field(default_factory=list)       # 'old:=new'
    clock_hz: Optional[float] = None     # publish /clock at this rate; None: no clock
    delay: float = 0.0                   # [s] before the first message (each loop)
    wait_for_subscribers: bool = False   # until every topic has a subscriber
    ack_timeout: float = DEFAULT_ACK_TIMEOUT
    keyboard: bool = True                # space pauses when stdin is a terminal
    realtime_priority: int = 0           # SCHED_FIFO priority of the player (0: normal)


@dataclass
class PlayReport:
    """What a playback did."""

    messages: int = 0
    topics: int = 0
    loops: int = 0
    bag_ns: int = 0              # bag time played (first to last message of each loop)
    wall_ns: int = 0             # wall time playing, pauses left out
    paused: int = 0              # times paused
    interrupted: bool = False
    unacknowledged: List[str] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)
    lateness: Lateness = field(default_factory=Lateness)

    @property
    def achieved_rate(self) -> Optional[float]:
        """Return bag time played over wall time, None when too short to tell."""
        if self.wall_ns <= 0 or self.bag_ns <= 0:
            return None
        return self.bag_ns / self.wall_ns

    def figures(self) -> dict:
        """Return the report's numbers (for JSON and the benchmark)."""
        return {'messages': self.messages, 'topics': self.topics, 'loops': self.loops,
                'bag_s': self.bag_ns * 1e-9, 'wall_s': self.wall_ns * 1e-9,
                'achieved_rate': self.achieved_rate,
                'messages_per_s': (self.messages / (self.wall_ns * 1e-9)
                                   if self.wall_ns > 0 else None),
                'interrupted': self.interrupted, **self.lateness.summary()}

    def line(self, rate: float) -> str:
        """Return the one-line summary printed at the end."""
        figures = self.figures()
        parts = [f'played {self.messages} messages on {self.topics} topics in '
                 f'{figures["wall_s"]:.2f} s']
        achieved = self.achieved_rate
        if achieved is not None:
            asked = 'as fast as possible' if math.isinf(rate) else f'rate {rate:g}'
            parts.append(f'{asked}, achieved {achieved:.3g}x')
        if figures['late_p50_ms'] is not None:
            parts.append(f'late p50 {figures["late_p50_ms"]:.3f} ms, p99 '
                         f'{figures["late_p99_ms"]:.3f} ms, max {figures["late_max_ms"]:.3f} ms')
        if self.loops > 1:
            parts.append(f'{self.loops} loops')
        if self.interrupted:
            parts.append('interrupted')
        return '; '.join(parts)


def playback_qos(profiles) -> QoSProfile:
    """
    Return the QoS to publish a topic with, from the offers the bag recorded.

    As rosbag2 adapts them: reliable unless an offer was best effort, transient local only if
    every offer was (a latched topic stays latched; no offer: volatile); keep last, the
    deepest keep-last depth offered (else `DEFAULT_DEPTH`); the shortest finite lifespan.
    """
    profiles = list(profiles)
    best_effort = any(p['reliability'] == 'best_effort' for p in profiles)
    transient_local = bool(profiles) and all(
        p['durability'] == 'transient_local' for p in profiles)
    depths = [p['depth'] for p in profiles if p['history'] == 'keep_last' and p['depth'] > 0]
    profile = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=max(depths) if depths else DEFAULT_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                    else DurabilityPolicy.VOLATILE))
    lifespans = [p['lifespan']['sec'] * 1_000_000_000 + p['lifespan']['nsec'] for p in profiles]
    finite = [ns for ns in lifespans if 0 < ns < bag.INFINITE_DURATION_NS]
    if finite:
        profile.lifespan = Duration(nanoseconds=min(finite))
    return profile


def parse_remaps(items, available) -> Dict[str, str]:
    """
    Return {recorded topic: new name} of ``old:=new`` items.

    :raises ParameterError: naming the item, when it is not ``old:=new``, ``old`` is not a
        topic of the bag, or ``new`` is not a valid topic name.
    """
    by_full = {full_name(name): name for name in available}
    remaps = {}
    for item in items:
        old, sep, new = item.partition(':=')
        if not sep or not old or not new:
            raise ParameterError(f'--remap {item!r} is not OLD:=NEW')
        if full_name(old) not in by_full:
            raise ParameterError(f'--remap {item!r}: the bag holds no topic {old}; its '
                                 f'topics: {", ".join(sorted(available))}')
        try:
            validate_topic_name(new)
        except InvalidTopicNameException as error:
            raise ParameterError(f'--remap {item!r}: {new!r} is not a topic name '
                                 f'({error})') from None
        remaps[by_full[full_name(old)]] = new
    return remaps


def _in_background(fd: int) -> bool:
    """Tell whether this process is a background job of terminal `fd` (cbreak would stop it)."""
    try:
        return os.tcgetpgrp(fd) != os.getpgrp()
    except OSError:
        return False                      # not our controlling terminal: no job control


class Keyboard:
    """Space toggles pause when stdin is a terminal: a thread reads it in cbreak mode."""

    def __init__(self, enabled: bool = True, stream=None):
        self.stream = stream if stream is not None else sys.stdin
        self.presses: queue.SimpleQueue = queue.SimpleQueue()
        self._stop = threading.Event()
        self._thread = None
        self._saved = None
        self.active = False
        if not enabled:
            return
        try:
            self._fd = self.stream.fileno()
            self.active = os.isatty(self._fd) and not _in_background(self._fd)
        except (AttributeError, OSError, ValueError):
            self.active = False           # no file descriptor: not a terminal

    def __enter__(self) -> 'Keyboard':
        """Put the terminal in cbreak mode and start reading keys."""
        if self.active:
            import termios
            import tty
            self._saved = termios.tcgetattr(self._fd)
            tty.setcbreak(self._fd)
            self._thread = threading.Thread(target=self._read, name='keyboard', daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        """Stop reading and give the terminal its settings back."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        if self._saved is not None:
            import termios
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved)

    def _read(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.1)
            if ready:
                key = os.read(self._fd, 1)
                if not key:
                    return                 # end of input
                if key == b' ':
                    self.presses.put(key)

    def toggles(self) -> int:
        """Return how many times space was pressed since the last call."""
        count = 0
        while not self.presses.empty():
            self.presses.get_nowait()
            count += 1
        return count


class Prefetch:
    """
    The window's messages, read by a thread of its own ahead of the playback.

    Reading is done a chunk at a time (decompressing it, splitting it into messages), which
    takes milliseconds per chunk: read in line, every chunk would make the messages after it
    that late, and read beside the playback it takes the GIL from it (the playback gets it
    back within the switch interval, `SWITCH_INTERVAL`, set while it runs). So the thread
    reads up to `AHEAD_BYTES` of message data before the clock starts (`wait_ready`): a
    recording of a minute at 1 kHz is then played with nothing read beside it. A longer one
    is read on as the playback frees the budget, in batches of `BATCH` messages.
    """

    BATCH = 256
    #: Message data held ahead of the playback: a minute of a 1 kHz run of this package.
    AHEAD_BYTES = 64 << 20
    #: [s] the interpreter's thread switch interval while prefetching (Python's is 5 ms).
    SWITCH_INTERVAL = 0.0002

    def __init__(self, bag_path, topics, start: int, end: int):
        self._batches: collections.deque = collections.deque()
        self._held = 0                        # bytes of message data in `_batches`
        self._changed = threading.Condition()
        self._closed = False
        self._ready = threading.Event()
        self._interval = sys.getswitchinterval()
        sys.setswitchinterval(self.SWITCH_INTERVAL)
        self._thread = threading.Thread(target=self._read, args=(bag_path, topics, start, end),
                                        name='prefetch', daemon=True)
        self._thread.start()

    def _put(self, item, size: int = 0) -> bool:
        """Hand `item` over once the budget has room; False when closed."""
        with self._changed:
            while self._held + size > self.AHEAD_BYTES and self._batches and not self._closed:
                self._ready.set()
                self._changed.wait()
            if self._closed:
                return False
            self._batches.append((item, size))
            self._held += size
            self._changed.notify_all()
            return True

    def wait_ready(self, timeout: float = 60.0) -> None:
        """Wait until the budget is full or the window read (or `timeout` s)."""
        self._ready.wait(timeout)

    def _read(self, bag_path, topics, start, end) -> None:
        batch, size = [], 0
        try:
            for message in bag.read_messages(bag_path, topics=topics):
                if message.log_time < start:
                    continue
                if message.log_time > end:
                    break
                batch.append(message)
                size += len(message.data)
                if len(batch) >= self.BATCH:
                    if not self._put(batch, size):
                        return
                    batch, size = [], 0
            if batch:
                self._put(batch, size)
            self._put(None)
        except Exception as error:       # handed to the playback, which raises it there
            self._put(error)
        finally:
            self._ready.set()

    def _get(self):
        with self._changed:
            while not self._batches:
                self._changed.wait()
            item, size = self._batches.popleft()
            self._held -= size
            self._changed.notify_all()
            return item

    def __iter__(self):
        """Yield the messages in log-time order; raise what the reading raised."""
        while True:
            batch = self._get()
            if batch is None:
                return
            if isinstance(batch, Exception):
                raise batch
            yield from batch

    def close(self) -> None:
        """Stop the reading thread (what it has read is dropped)."""
        with self._changed:
            self._closed = True
            self._changed.notify_all()
        self._thread.join(timeout=5.0)
        sys.setswitchinterval(self._interval)


class Player:
    """One playback of a bag (see the module docstring); `run` plays it."""

    def __init__(self, bag_path, options: PlayOptions, context=None, out=None):
        if not options.rate > 0 or math.isnan(options.rate):
            raise ParameterError(f'--rate must be positive, not {options.rate}')
        if options.clock_hz is not None and not (0 < options.clock_hz < math.inf):
            raise ParameterError(f'--clock must be a positive rate in Hz, not '
                                 f'{options.clock_hz}')
        if options.playback_duration is not None and not options.playback_duration >= 0:
            raise ParameterError('--playback-duration must be positive, not '
                                 f'{options.playback_duration}')
        self.bag = bag_path
        self.options = options
        self.out = out if out is not None else sys.stderr
        self.report = PlayReport()
        described = bag.bag_topics(bag_path)
        names = bag.select_topics(list(described), options.topics, options.exclude_topics,
                                  f'bag {bag_path}')
        self.remaps = parse_remaps(options.remaps, list(described))
        end = (None if options.playback_duration is None
               else options.start_offset + options.playback_duration)
        self.window = window(bag_path, options.start_offset, end,
                             names=('--start-offset', '--start-offset + --playback-duration'))
        if options.clock_hz is not None and any(full_name(n) == _CLOCK_TOPIC for n in names):
            names = [n for n in names if full_name(n) != _CLOCK_TOPIC]
            self.note('the recorded /clock is left out: --clock publishes the bag time')
        self.types = {}
        for name in names:
            try:
                message_class(described[name].type_name)
            except BagError as error:
                self.note(f'not playing {name}: {error}')
                continue
            self.types[name] = described[name]
        if not self.types:
            raise BagError(f'nothing of bag {bag_path} to play: no topic selected whose type '
                           'is installed here')
        self.report.topics = len(self.types)
        self.context = context
        self.node = None
        self.publishers = {}
        self.clock = None
        self.keyboard = None
        self.stop = []                # the signals received
        self._pace = None             # of the loop being played
        self._next_tick = 0           # [ns] wall time of the next /clock
        self._clock_ns = 0            # the newest log time published (/clock at rate max)

    def note(self, text: str) -> None:
        """Say something worth knowing, and keep it for the report."""
        self.report.notes.append(text)
        print(f'pendulum3d bag play: {text}', file=self.out, flush=True)

    # Setting up --------------------------------------------------------------------------

    def _start_node(self) -> None:
        self.node = rclpy.create_node(NODE_NAME, context=self.context,
                                      start_parameter_services=False, enable_rosout=False)
        for name, topic in self.types.items():
            self.publishers[name] = self.node.create_publisher(
                message_class(topic.type_name), self.remaps.get(name, full_name(name)),
                playback_qos(topic.offered_qos_profiles))
        if self.options.clock_hz is not None:
            self.clock = self.node.create_publisher(message_class(_CLOCK_TYPE), _CLOCK_TOPIC,
                                                    qos.CLOCK)

    def _wait_for_subscribers(self) -> bool:
        waiting = list(self.publishers.values())
        said = False
        while waiting and not self.stop:
            waiting = [p for p in waiting if p.get_subscription_count() == 0]
            if waiting and not said:
                self.note('waiting for a subscriber on '
                          + ', '.join(p.topic_name for p in waiting))
                said = True
            time.sleep(0.02)
        return not self.stop

    def _sleep(self, seconds: float) -> bool:
        deadline = time.monotonic() + seconds
        while not self.stop and time.monotonic() < deadline:
            time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
        return not self.stop

    # Playing -----------------------------------------------------------------------------

    def run(self) -> PlayReport:
        """Play the bag (every loop) until its end, or a signal; return the report."""
        environment.apply_to_this_process()
        handlers = self._catch_signals()
        own_context = self.context is None
        if own_context:
            self.context = rclpy.Context()
            rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            self._start_node()
            if self.options.realtime_priority:
                # Every thread (DDS's too), on one CPU, as the loop's nodes can run.
                run_at_realtime_priority(self.options.realtime_priority, self.node.get_logger())
            # The start-up objects (rclpy, the topics) frozen out of the collector, as the
            # nodes do: a full collection is then no pause in the playback.
            gc.collect()
            gc.freeze()
            with Keyboard(self.options.keyboard) as self.keyboard:
                if self.keyboard.active:
                    print('pendulum3d bag play: press space to pause and resume, Ctrl-C to '
                          'stop', file=self.out, flush=True)
                if self.options.wait_for_subscribers and not self._wait_for_subscribers():
                    return self._finish()
                while not self.stop:
                    if self.options.delay and not self._sleep(self.options.delay):
                        break
                    self.report.loops += 1
                    if not self._play_once() or not self.options.loop:
                        break
            return self._finish()
        finally:
            if self.node is not None:
                self.node.destroy_node()
            if own_context:
                rclpy.try_shutdown(context=self.context)
            for signum, handler in handlers.items():
                signal.signal(signum, handler)

    def _catch_signals(self) -> dict:
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {signum: signal.signal(signum, lambda number, _: self.stop.append(number))
                for signum in (signal.SIGINT, signal.SIGTERM)}

    def _finish(self) -> PlayReport:
        self.report.interrupted = bool(self.stop)
        timeout = self.options.ack_timeout
        if timeout > 0:
            deadline = time.monotonic() + timeout
            for name, publisher in self.publishers.items():
                if publisher.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                    continue
                left = max(0.0, deadline - time.monotonic())
                if not publisher.wait_for_all_acked(Duration(seconds=left)):
                    self.report.unacknowledged.append(name)
            if self.report.unacknowledged:
                self.note(f'not every subscriber acknowledged within {timeout:g} s: '
                          + ', '.join(self.report.unacknowledged))
        return self.report

    def _play_once(self) -> bool:
        """Play the window once; return False when stopped by a signal."""
        span = self.window
        prefetch = Prefetch(self.bag, list(self.publishers), span.start, span.end)
        messages = iter(prefetch)
        # Read ahead before the clock starts: opening the files (their summaries, the first
        # chunks) is not the first messages' lateness.
        prefetch.wait_ready()
        pending = next(messages, None)
        pace = self._pace = Pace(self.options.rate, span.start, time.monotonic_ns())
        self._next_tick = pace.t0_ns
        self._clock_ns = span.start
        publishers = self.publishers
        add_lateness = self.report.lateness.values.append
        now_ns = time.monotonic_ns
        presses = self.keyboard.presses
        ticking = self.clock is not None
        first = last = None
        played = 0
        try:
            for message in itertools.chain((pending,) if pending else (), messages):
                log_time = message.log_time
                deadline = pace.deadline(log_time)
                if ticking or now_ns() < deadline or not presses.empty():
                    if not self._wait(log_time):
                        return False
                    deadline = pace.deadline(log_time)
                add_lateness(now_ns() - deadline)
                publishers[message.topic].publish(message.data)
                self._clock_ns = log_time
                played += 1
                if first is None:
                    first = log_time
                last = log_time
                if self.stop:
                    return False
            return True
        finally:
            prefetch.close()
            self.report.messages += played
            if first is not None:
                self.report.bag_ns += last - first
            self.report.wall_ns += pace.played_wall_ns(now_ns())

    def _wait(self, log_time: int) -> bool:
        """Wait until the message logged at `log_time` is due; False when stopped."""
        pace = self._pace
        while True:
            if self.stop:
                return False
            toggles = self.keyboard.toggles()
            for _ in range(toggles):
                paused = pace.toggle(time.monotonic_ns())
                self.report.paused += paused
                print(f'pendulum3d bag play: {"paused" if paused else "playing"}',
                      file=self.out, flush=True)
            now = time.monotonic_ns()
            wake = math.inf
            if self.clock is not None:
                if now >= self._next_tick:
                    self._tick(now, log_time)
                wake = self._next_tick
            if not pace.paused:
                deadline = pace.deadline(log_time)
                if now >= deadline:
                    return True
                wake = min(wake, deadline)
            gap = min(wake - now, MAX_SLEEP_NS)
            if gap > SPIN_NS:
                time.sleep((gap - SPIN_NS) * 1e-9)

    def _tick(self, now: int, due: int) -> None:
        """Publish /clock with the bag's time, never past `due`; schedule the next tick."""
        pace = self._pace
        # Never past the message about to go out: a node on sim time sees no instant whose
        # messages it has not been sent (a late playback would otherwise run ahead of them).
        bag_ns = self._clock_ns if math.isinf(pace.rate) else min(pace.bag_time(now), due)
        self.clock.publish(clock_bytes(max(0, bag_ns)))
        period = round(1e9 / self.options.clock_hz)
        self._next_tick += period
        if self._next_tick <= now:            # fell behind (a pause, a stall): no burst
            self._next_tick = now + period


def play(bag_path, options: Optional[PlayOptions] = None, out=None) -> PlayReport:
    """Play a bag with `options` (see `PlayOptions`); return what was played."""
    return Player(bag_path, options or PlayOptions(), out=out).run()
