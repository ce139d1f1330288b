"""
The `recorder` node: the topics of the set, as serialized messages, into a rosbag2-layout bag.

``ros2 run pendulum3d_ros recorder --ros-args -p output:=runs/x`` (or
``recorder`` from lib/pendulum3d_ros on the pip path) writes ``runs/x/metadata.yaml`` and
``runs/x/x_0.mcap`` as ``ros2 bag record -s mcap`` would (see `pendulum3d_ros.bag`); with
``max_bag_size`` (bytes) or ``max_bag_duration`` (s of log time) set, it splits as
``ros2 bag record --max-bag-size/--max-bag-duration`` does: ``x_1.mcap``, ``x_2.mcap`` ...,
each a complete MCAP, all listed in metadata.yaml.

What is recorded: every topic that has a publisher (``/clock`` included), looked for again
every ``discovery_period`` so that topics appearing later are recorded too; or, when
``topics`` or ``topic_pattern`` is set, the topics named there (relative names resolved in the
node's namespace) and those whose full name the pattern matches (``re.search``). Topics in
``exclude_topics`` (default ``/rosout`` and ``/parameter_events``) and hidden topics (a name
part starting with ``_``) are left out unless named in ``topics``.

How: one subscription per topic with ``raw=True``, so messages stay CDR bytes and nothing is
decoded on the hot path, and no executor dispatches them: every ``POLL_PERIOD`` the spin loop takes
every message waiting in every reader (`Recorder.take`), so the recorder wakes a hundred times a
second instead of once per message (doc/decisions/0008); the executor runs its timers and parameter
services. A subscription's QoS follows the publishers' offers as rosbag2's
``adapt_request_to_offers`` does: reliable when every publisher offers reliable (else best effort),
transient local when every publisher offers it (so a latched topic such as ``active_controller`` is
received even if published before the recorder started). Unlike rosbag2 (keep last 10) the history
keeps all by default (``queue_depth`` 0): messages from reliable publishers queue up in a lagging
recorder's reader instead of being replaced, so a burst longer than the depth is recorded whole;
``queue_depth`` N keeps the last N. The offers and the publishers' type hash go into the channel
metadata. A recorder that did not run for longer than ``STALL`` (stopped, or starved by the
machine's load) says so and counts it. After each take it reports on ``_progress`` the newest step
it holds on every per-step topic (state, torque, x1, s): in lockstep the plant waits for it
(`plumbing.back_pressure`), so nothing is lost whatever the load. In real time the loop does not
wait; the publishers keep the last `qos.HISTORY` messages of a topic for a reader that has not
received them (about three seconds at 1 kHz), and what a recorder starved for longer loses is
counted exactly, per topic: DDS's message-lost status of each reader (polled every flush period and
at the end, not through the executor: rclpy's EventsExecutor deadlocked taking it) counts those it
will never deliver; they are logged as an error and in the final report's ``lost``. A publisher
that appears later and could not match the subscription (best effort, or volatile, beside a
reliable or transient local one) is found at the next look: the topic is subscribed again with the
weaker QoS, said in the log and counted in the final report.

Scheduling: normal. Under SCHED_IDLE it gives the loop more CPU, but in a long run under load
it is starved, falls behind, and what its readers cannot hold is dropped
(doc/decisions/0015).

Health: every second on /diagnostics (`ros.diagnostics`): messages written, lost, the longest
wait of a message in the readers since the last look (lag), stalls.

Memory: a reader that lags holds its backlog in Fast DDS's history; the recorder's readers
free it once taken, and the freed memory goes back to the system every flush period
(`environment.free_reader_memory`).

Run description: ``custom_data`` (``-p 'custom_data:=[scenario=upright, T_c=4.0]'``) is a list of
``key=value`` strings, written as string pairs into metadata.yaml's ``custom_data`` map and into
the MCAP ``rosbag2`` metadata record (where rosbag2 keeps it too); `parse_custom_data` refuses
an item without ``=``, with an empty key or a key holding white space, and a repeated key.
``pendulum3d bag metrics`` and ``bag plot`` read the run's scenario, controller, integrator,
dt, duration, T_c and settle_tol from there.

Times: the log time is the receive time: with ``use_sim_time`` the simulated time of the last
``/clock`` received (0 before the first one, as ``ros2 bag record --use-sim-time`` logs it;
mixing in wall times would make the bag's duration meaningless), otherwise the wall time DDS
received the message at. The publish time is the message's own
stamp when its type begins with a builtin_interfaces/Time (a std_msgs/Header first, or a
Clock), read from the 8 bytes after the CDR encapsulation header without decoding; otherwise
it is the log time.

Layout: the Foxglove layout of `pendulum3d_ros.bag.layout` goes next to the bag as
``runs/x/pendulum3d.foxglove.json``.

Ending: SIGINT and SIGTERM end it the same way. The recorder's own handlers (rclpy's are not
installed) only take note; between turns the spin loop sees it, keeps recording what is
still arriving (what publishers already sent and the reader had not yet taken) until nothing
came for ``DRAIN_QUIET`` seconds, then closes the bag: the open chunk, the summary and index,
the rosbag2 metadata record and metadata.yaml, holding every message received. It spins
the nodes' executor (`node_process.executor.make_executor`). After a SIGKILL the file is
readable up to its last written chunk (a chunk is closed every ``flush_period`` or when it
reaches ``chunk_size``) and ``pendulum3d bag reindex DIR`` finishes it. A bag that cannot be
written (disk full, its folder removed: checked at every flush) ends the recorder with exit
code 2 and an error saying so; its file is left readable up to its last complete chunk. A
message too short to hold its stamp is recorded with the log time as publish time, and
counted. At the end the recorder writes its final report (`ros/final_report.py`).
"""

from collections import Counter
from operator import itemgetter
import os
import re
import signal
import sys
import time

from pendulum3d_ros.bag import BagWriter
from pendulum3d_ros.bag import dump_qos_profiles
from pendulum3d_ros.bag import has_leading_stamp
from pendulum3d_ros.bag import leading_stamp_ns
from pendulum3d_ros.bag.layout import write_layout
from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.exceptions import Pendulum3dError
from pendulum3d_ros.plumbing.topic_table import PER_STEP
from pendulum3d_ros.ros import diagnostics, environment, final_report, param_declaration
from pendulum3d_ros.ros.msg_convert import message_class
from pendulum3d_ros.ros.node_process.executor import make_executor
from pendulum3d_ros.ros.node_process.memory import return_free_memory
from pendulum3d_ros.ros.node_process.run import start_node_process
from pendulum3d_ros.ros.polled_readers import PolledReaders, take_waiting
from pendulum3d_ros.ros.qos import offered_qos_dict, policy_name, subscription_qos
import rclpy
from rclpy.clock import Clock
from rclpy.clock import ClockType
from rclpy.event_handler import QoSSubscriptionEventType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import InvalidHandle
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

NODE_NAME = 'recorder'
#: The recorder's parameters (`core.node_param_table.Recording`), declared read-only.
SPECS = param_declaration.specs(NODE_NAME)

# After SIGINT/SIGTERM: record on until nothing arrived for DRAIN_QUIET s, DRAIN_LIMIT s at most.
DRAIN_QUIET = 0.5
DRAIN_LIMIT = 30.0
#: [s] between two takes of every reader's waiting messages.
POLL_PERIOD = 0.01
#: [s] wall between two turns of the spin loop (each waits POLL_PERIOD at most) that is a
#: stall.
STALL = 0.3


def _type_hash_string(endpoints) -> str:
    for endpoint in endpoints:
        text = str(endpoint.topic_type_hash)
        if text.startswith('RIHS'):
            return text
    return ''


def parse_custom_data(items) -> dict:
    """
    Return the ``custom_data`` mapping of a list of ``key=value`` strings, in their order.

    The value is everything after the first ``=`` (it may be empty or hold ``=``).

    :raises ParameterError: naming the item, when it has no ``=``, its key is empty or holds
        white space, or its key was given before.
    """
    out = {}
    for item in items:
        key, sep, value = str(item).partition('=')
        if not sep or not key or any(c.isspace() for c in key):
            raise ParameterError(
                f'parameter custom_data: item {item!r} is not key=value (a non-empty key '
                'without white space, then =, then the value)')
        if key in out:
            raise ParameterError(
                f'parameter custom_data: item {item!r} repeats the key {key!r}')
        out[key] = value
    return out


def _is_hidden(topic: str) -> bool:
    return any(part.startswith('_') for part in topic.split('/'))


class Recorder(PolledReaders, Node):
    """Record topics into a rosbag2-layout MCAP bag (see the module docstring)."""

    def __init__(self, **kwargs):
        self.polled = {}                      # topic -> its reader (PolledReaders)
        self._lost_status = {}                # topic -> the reader's message-lost status
        self.lost = Counter()                 # topic -> messages DDS will never deliver
        super().__init__(NODE_NAME, **kwargs)
        self.init_progress(self.resolve_topic_name(name) for name in PER_STEP)
        param_declaration.declare(self, SPECS)
        settings = self._read_parameters()
        self._topics = {self.resolve_topic_name(name) for name in settings['topics']}
        self._pattern = settings['topic_pattern']
        self._exclude = set(settings['exclude_topics'])
        self._queue_depth = settings['queue_depth']
        # [last /clock stamp] under use_sim_time (0 until the first), [None] on wall time.
        self._sim_ns = [0 if self.get_parameter('use_sim_time').value else None]
        self._refused = set()
        self.counts = {'unparsable_stamps': 0, 'resubscribed': 0, 'stalls': 0, 'stalled_s': 0.0}
        self.lag_ns = 0                       # the longest wait of a message since the last look
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._bag = BagWriter(
            settings['output'], compression=settings['compression'],
            chunk_size=settings['chunk_size'], flush_period=settings['flush_period'],
            custom_data=settings['custom_data'], max_bag_size=settings['max_bag_size'],
            max_bag_duration=settings['max_bag_duration'])
        self._bag.start()
        write_layout(settings['output'])      # the Foxglove layout, next to the bag
        try:
            self._discovery_timer = self.create_timer(
                settings['discovery_period'], self._discover, clock=steady)
            self._flush_timer = self.create_timer(
                settings['flush_period'], self._flush, clock=steady)
            diagnostics.Health(self, self.health)
            self.get_logger().info(
                f'recording to {self._bag.path} (compression {settings["compression"]}, '
                f'chunks of {settings["chunk_size"]} B, flushed every '
                f'{settings["flush_period"]} s)')
            self._discover()
        except BaseException:
            # main() has no node to close yet (a signal now raises KeyboardInterrupt here).
            self._bag.close()
            raise

    # Parameters ---------------------------------------------------------------------------

    def _read_parameters(self) -> dict:
        settings = param_declaration.values(self, SPECS)
        settings['topics'] = list(settings['topics'] or [])
        settings['custom_data'] = parse_custom_data(settings['custom_data'] or [])
        if not settings['output']:
            raise ParameterError('parameter output (the bag folder) is required')
        # The compression is BagWriter's to check (its BagError ends the node, exit 2).
        pattern = settings['topic_pattern'] or ''
        try:
            settings['topic_pattern'] = re.compile(pattern) if pattern else None
        except re.error as error:
            raise ParameterError(
                f'parameter topic_pattern {pattern!r} is not a regular expression: '
                f'{error}') from None
        settings['exclude_topics'] = list(settings['exclude_topics'] or [])
        return settings

    def take(self) -> int:
        """
        Write every message waiting in the recorded topics' readers; return how many.

        In the order they were received (the DDS receive time of each), so that a message's
        log time is the last /clock received before it (up to a message received while the
        readers were being emptied, which may be written in the next batch).
        """
        batch = []
        for topic, subscription in self.polled.items():
            taken = [(info['received_timestamp'], subscription.callback, data)
                     for data, info in take_waiting(subscription)]
            if taken:
                self.took(topic, taken[-1][2])
            batch.extend(taken)
        batch.sort(key=itemgetter(0))
        if batch and batch[0][0]:      # how long the oldest message waited to be written
            self.lag_ns = max(self.lag_ns, time.time_ns() - batch[0][0])
        for received_ns, write, data in batch:
            write(data, received_ns)
        self.report_progress()
        return len(batch)

    def health(self) -> tuple:
        """Return the recording's health for /diagnostics: messages, lost, lag, stalls."""
        lag_s, self.lag_ns = self.lag_ns * 1e-9, 0
        lost = sum(self.lost.values())
        figures = {'messages': self._bag.message_count, 'lost': lost,
                   'lag_s': lag_s, 'stalls': self.counts['stalls'], 'bag': str(self._bag.path)}
        if lost:
            return 'ERROR', f'{lost} messages lost', figures
        if self.counts['stalls'] or lag_s > 1.0:
            return 'WARN', 'falling behind', figures
        return 'OK', f'{self._bag.message_count} messages recorded', figures

    # Discovery ----------------------------------------------------------------------------

    def _selected(self, topic: str) -> bool:
        if topic in self._topics:
            return True
        if topic in self._exclude or _is_hidden(topic):
            return False
        if self._pattern is not None and self._pattern.search(topic):
            return True
        return not self._topics and self._pattern is None

    def _discover(self) -> None:
        """Subscribe to every selected topic that has a publisher and no subscription yet."""
        if not self.context.ok():
            return
        try:
            self._discover_topics()
        except (_rclpy.RCLError, InvalidHandle):
            if self.context.ok():
                raise
            # The context was shut down (a signal) during the look: as above.

    def _discover_topics(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.polled:
                self._adapt(topic, types)
                continue
            if topic in self._refused:
                continue
            if not self._selected(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far; look again later
            self._subscribe(topic, types, publishers)

    def _adapt(self, topic, types) -> None:
        """Subscribe again, with weaker QoS, if a publisher cannot match the subscription."""
        current = self.polled[topic].qos_profile
        offered = [e.qos_profile for e in self.get_publishers_info_by_topic(topic)
                   if e.topic_type == types[0]]
        needed = subscription_qos(offered, self._queue_depth)
        if not offered or (needed.reliability, needed.durability) == (
                current.reliability, current.durability) or (
                current.reliability == ReliabilityPolicy.BEST_EFFORT
                and current.durability == DurabilityPolicy.VOLATILE):
            return
        self.get_logger().warning(
            f'a publisher of {topic} offers {policy_name(needed.reliability)}, '
            f'{policy_name(needed.durability)}: subscribing again with that QoS (what was in '
            'flight at that instant may be missing)')
        self.take()                # what the old reader holds
        self.count_lost()
        self._unsubscribe(topic)
        self.counts['resubscribed'] += 1
        self._subscribe(topic, types, self.get_publishers_info_by_topic(topic), adding=False)

    def _subscribe(self, topic, types, publishers, adding: bool = True) -> None:
        type_name = types[0]
        if len(types) > 1:
            self.get_logger().warning(
                f'topic {topic} has several types {types}; recording {type_name}')
        try:
            msg_type = message_class(type_name)
        except BagError as error:
            self.get_logger().error(f'not recording {topic}: {error}')
            self._refused.add(topic)
            return
        offered = [endpoint.qos_profile for endpoint in publishers
                   if endpoint.topic_type == type_name]
        qos = subscription_qos(offered, self._queue_depth)
        if adding:
            self._bag.add_topic(topic, type_name,
                                dump_qos_profiles(offered_qos_dict(p) for p in offered),
                                _type_hash_string(publishers))
        # No rclpy default event handlers: one left behind by `_unsubscribe` raises InvalidHandle.
        subscription = self.create_subscription(
            msg_type, topic, self._writer_for(topic, has_leading_stamp(type_name)), qos,
            raw=True, event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        self.polled[topic] = subscription
        with subscription.handle:
            self._lost_status[topic] = _rclpy.EventHandle(
                subscription.handle, QoSSubscriptionEventType.RCL_SUBSCRIPTION_MESSAGE_LOST)
        self.get_logger().info(
            f'recording {topic} [{type_name}] '
            f'{policy_name(qos.reliability)}, {policy_name(qos.durability)}')

    def _unsubscribe(self, topic: str) -> None:
        """Destroy the reader of `topic` and its message-lost status."""
        self._lost_status.pop(topic).destroy_when_not_in_use()
        self.destroy_subscription(self.polled.pop(topic))

    def count_lost(self) -> None:
        """Add what each reader's message-lost status counted since the last look; say so."""
        for topic, status in self._lost_status.items():
            with status:
                lost = status.take_event()
            if lost is not None and lost.total_count_change > 0:
                self.lost[topic] += lost.total_count_change
                self.get_logger().error(
                    f'{lost.total_count_change} messages of {topic} lost ({self.lost[topic]} '
                    'in all): DDS will never deliver them (the recorder was stopped or starved '
                    "for longer than the publisher's history holds)")

    def _writer_for(self, topic: str, stamped: bool):
        """Return the writer of ``topic``'s messages (CDR bytes, receive time) into the bag."""
        write = self._bag.write
        sim = self._sim_ns
        wall_ns = time.time_ns

        def stamp(data: bytes, log_time: int) -> int:
            try:
                return leading_stamp_ns(data)
            except BagError as error:
                self.counts['unparsable_stamps'] += 1
                self.get_logger().warning(f'{topic}: {error}: recorded with its log time',
                                          throttle_duration_sec=1.0)
                return log_time

        if topic == '/clock' and stamped and sim[0] is not None:
            def on_clock(data: bytes, _received_ns: int) -> None:
                sim[0] = stamp(data, sim[0])         # the sim time every log time takes
                write(topic, data, sim[0], sim[0])
            return on_clock

        def on_message(data: bytes, received_ns: int) -> None:
            # use_sim_time: the last /clock received (0 before the first), as the node's
            # clock would give it, without a Time object per message; else the DDS receive
            # time (the wall time now where the rmw gives none).
            log_time = sim[0] if sim[0] is not None else received_ns or wall_ns()
            write(topic, data, log_time, stamp(data, log_time) if stamped else log_time)

        return on_message

    def _flush(self) -> None:
        """Close the chunk if due; give back what the readers' samples held (see main)."""
        self._bag.maybe_flush()
        return_free_memory()
        self.count_lost()

    # Closing ------------------------------------------------------------------------------

    @property
    def bag(self) -> BagWriter:
        """Return the bag being written."""
        return self._bag

    def drain(self, executor) -> None:
        """Keep recording until nothing has arrived for DRAIN_QUIET s (DRAIN_LIMIT at most)."""
        deadline = time.monotonic() + DRAIN_LIMIT
        quiet_since = time.monotonic()
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=POLL_PERIOD)
            if self.take():
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since > DRAIN_QUIET:
                return

    def destroy_node(self) -> None:
        self.count_lost()
        for topic in list(self.polled):
            self._unsubscribe(topic)
        super().destroy_node()

    def spun(self, since: float) -> None:
        """Note a turn of the spin loop begun at `since`; say so if it took a stall."""
        now = time.monotonic()
        if now - since > STALL:
            self.counts['stalls'] += 1
            self.counts['stalled_s'] = round(self.counts['stalled_s'] + now - since, 3)
            self.get_logger().warning(
                f'the recorder did not take for {now - since:.2f} s (stopped, or starved by '
                'the load): what its readers could not receive meanwhile is counted as lost')

    def close(self) -> None:
        """Finish the bag (idempotent); see `BagWriter.close`."""
        first = not self._bag.closed
        try:
            metadata = self._bag.close()
        except BagError as error:
            metadata = None
            get_logger(NODE_NAME).error(str(error))
        if not first:
            return
        logger = get_logger(NODE_NAME)
        if metadata is not None:
            logger.info(f'wrote {metadata["message_count"]} messages on '
                        f'{len(metadata["topics_with_message_count"])} topics to '
                        f'{self._bag.path}')
        else:
            logger.error(f'the bag {self._bag.path} is not finished (no summary, no '
                         'metadata.yaml): readable up to its last complete chunk; '
                         f'`pendulum3d bag reindex {self._bag.path}` finishes it')
        figures = final_report.RecorderReport(
            messages=self._bag.message_count, finished=metadata is not None, **self.counts,
            lost=dict(self.lost), process=final_report.Process.now())
        try:
            final_report.write(NODE_NAME, figures)
        except OSError as error:
            logger.error(f'the final report was not written: {error}')
        logger.info('final report: ' + jsonfile.compact(figures))


def main(args=None) -> int:
    """Run the recorder until SIGINT or SIGTERM, take what is still arriving, finish the bag."""
    stop = []
    start_node_process()                       # ends with its launcher, as every node
    environment.free_reader_memory(os.environ)  # a backlog's memory freed once taken
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # Only take note of a signal: the loop below ends between turns, so no write is cut
    # in half, and the context stays up to take what the publishers already sent.
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda number, _frame: stop.append(number))
    node = None
    status = 0
    try:
        node = Recorder()
        executor = make_executor()
        executor.add_node(node)
        turn = time.monotonic()
        while not stop:
            executor.spin_once(timeout_sec=POLL_PERIOD)
            node.spun(turn)     # a stall: a turn without the take, which works off a backlog
            node.take()
            turn = time.monotonic()
        node.drain(executor)
    except Pendulum3dError as error:
        get_logger(NODE_NAME).error(str(error))
        status = 2
    finally:
        if node is not None:
            node.destroy_node()
            node.close()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
