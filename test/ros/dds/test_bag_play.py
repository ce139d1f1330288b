"""
`pendulum3d bag play` over real DDS: what it publishes is what the bag holds.

- record -> play -> record: a 1 s closed-loop run recorded by the package's recorder, played
  back (``bag play`` in its own process) into a second recorder; the second bag holds the
  first's messages, byte for byte and in order on every topic (as rosbags reads both), and
  ``bag metrics`` of the two are equal;
- rosbag2's own split bag (``../shared/fixtures/rosbag2/wbag``, five files, 6074 messages)
  and a bag rosbags wrote in three files overlapping in log time reach a subscriber in this
  process whole, in order on each topic (a type installed nowhere is named and left out);
- ``--clock``: a node with ``use_sim_time`` follows the bag's time (rosbag2's ``talker``,
  recorded in 2020), a remapped topic arrives under its new name;
- SIGINT ends a looping playback with exit 0 and the summary line;
- bad input is refused, named, with exit 2.

What is compared comes from independent readers (rosbags, mcap), never from the player.
"""

import contextlib
from pathlib import Path
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from helpers.bags import rosbags_raw
from helpers.foreign_bags import merge_into_split_bag, STRING, VECTOR, WRENCH, write_rosbags_bag
from helpers.paths import FIXTURES
from mcap.reader import make_reader
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.cli.main import main as cli_main
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.environment import executable
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.msg_convert import message_class
from pendulum3d_ros.ros.player import Prefetch
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import String
import yaml


TIMEOUT = 60.0
AFTER_EXIT = 10.0
TYPES = {'/x1': VECTOR, '/s': VECTOR, '/torque': WRENCH, '/active_controller': STRING}
KEEP_ALL = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def fixture(name: str) -> Path:
    path = FIXTURES / name
    if not (path / 'metadata.yaml').is_file():
        pytest.skip(f'rosbag2 fixture {path} is not there (../shared/fixtures beside the repo)')
    return path


def pendulum3d(*args) -> list:
    return [str(executable('pendulum3d')), *map(str, args)]


def rosbags_by_topic(bag_dir) -> dict:
    """Return {topic: [bytes]} in log-time order, as rosbags reads the bag."""
    out = {}
    for topic, _, data in rosbags_raw(bag_dir)[0]:
        out.setdefault(topic, []).append(data)
    return out


def mcap_by_topic(bag_dir) -> dict:
    """Return {topic: [bytes]} as mcap's reader reads the files metadata.yaml lists."""
    metadata = yaml.safe_load((bag_dir / 'metadata.yaml').read_text())
    out = {}
    for name in metadata['rosbag2_bagfile_information']['relative_file_paths']:
        with open(bag_dir / name, 'rb') as stream:
            for _, channel, message in make_reader(stream).iter_messages(log_time_order=True):
                out.setdefault(channel.topic, []).append(message.data)
    return out


@contextlib.contextmanager
def listener(context, name: str, **options):
    """Yield (node, executor): a node of this process in `context` and the executor it spins."""
    node = rclpy.create_node(name, context=context, **options)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()


@contextlib.contextmanager
def playing(domain_id: int, *args):
    """Yield `pendulum3d bag play ARGS` running on the test's domain; killed if still running."""
    player = subprocess.Popen(pendulum3d('bag', 'play', *args),
                              env=environment.ros_environment(domain_id),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        yield player
    finally:
        if player.poll() is None:
            player.kill()


def spin_until(executor, predicate, what: str, process=None, timeout=TIMEOUT) -> None:
    """Spin until `predicate`; once `process` has exited, for AFTER_EXIT s more at most."""
    deadline = time.monotonic() + timeout
    exited = False
    while not predicate():
        if not exited and process is not None and process.poll() is not None:
            # Its messages may still wait in this process's readers, taken one per spin.
            deadline = min(deadline, time.monotonic() + AFTER_EXIT)
            exited = True
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting for {what}'
                        + (' (the player had exited)' if exited else ''))
        executor.spin_once(timeout_sec=0.01)


def test_record_play_record_gives_the_same_messages_and_metrics(domain_id, tmp_path):
    first = tmp_path / 'first'
    outcome = run_closed_loop(RunSpec('upright', controller='gsmc', duration=1.0, domain=domain_id,
                                      record=str(first), logs=str(tmp_path / 'logs'),
                                      parameters={'torque_timeout': 120.0},
                                      viz=False), progress=False)
    assert not outcome.messages, outcome.messages
    described = yaml.safe_load((first / 'metadata.yaml').read_text())
    custom = described['rosbag2_bagfile_information']['custom_data']
    env = environment.ros_environment(domain_id)
    second = tmp_path / 'second'
    # The second recorder as the first ran: on sim time (the played /clock), the same run
    # description; it records every topic it finds, i.e. what the player publishes.
    recorder = subprocess.Popen(
        [str(executable('recorder')), '--ros-args', '-p', f'output:={second}',
         '-p', 'discovery_period:=0.1', '-p', 'use_sim_time:=true',
         '-p', 'custom_data:=[' + ', '.join(f'{k}={v}' for k, v in custom.items()) + ']'],
        env=env, stdout=open(tmp_path / 'recorder.log', 'w'), stderr=subprocess.STDOUT)
    try:
        played = subprocess.run(pendulum3d('bag', 'play', first, '--wait-for-subscribers'),
                                env=env, capture_output=True, text=True, timeout=300)
        assert played.returncode == 0, played.stderr
        assert f'played {sum(len(v) for v in rosbags_by_topic(first).values())} messages' in (
            played.stdout)
    finally:
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(TIMEOUT) == 0, (tmp_path / 'recorder.log').read_text()
    recorded, replayed = rosbags_by_topic(first), rosbags_by_topic(second)
    # /diagnostics: the played loop health is among the second recorder's own, each status
    # decoded (its CDR may be padded to 4 bytes when played: a string ends it).

    def statuses(messages):
        return [(s.name, s.message, [(v.key, v.value) for v in s.values])
                for m in messages for s in deserialize_message(m, DiagnosticArray).status]
    replayed_health = statuses(replayed.pop('/diagnostics'))
    assert all(s in replayed_health for s in statuses(recorded.pop('/diagnostics')))
    assert set(replayed) == set(recorded)
    for topic, messages in recorded.items():
        assert replayed[topic] == messages, topic          # same bytes, same order
    assert bag_metrics(second) == bag_metrics(first)


def test_rosbag2s_split_bag_plays_completely(context, domain_id):
    source = fixture('wbag')
    expected = mcap_by_topic(source)
    assert sum(map(len, expected.values())) == 6074
    with listener(context, 'wbag_listener') as (node, executor):
        received = {topic: [] for topic in expected}
        for topic in expected:
            node.create_subscription(String, topic, lambda msg, t=topic: received[t].append(msg),
                                     KEEP_ALL, raw=True)
        with playing(domain_id, source, '--wait-for-subscribers') as player:
            spin_until(executor, lambda: sum(map(len, received.values())) >= 6074,
                       'the 6074 messages of wbag', player)
            out, err = player.communicate(timeout=TIMEOUT)
    assert player.returncode == 0, err
    assert 'played 6074 messages on 8 topics' in out
    assert {topic: len(got) for topic, got in received.items()} == {
        topic: len(messages) for topic, messages in expected.items()}
    for topic, messages in expected.items():
        for got, stored in zip(received[topic], messages):
            # The stored bytes, in order; DDS pads a payload to a multiple of 4 bytes (the
            # writer of wbag did not), with zeros.
            assert got[:len(stored)] == stored and got[len(stored):] == bytes(-len(stored) % 4)


def test_the_read_ahead_keeps_to_its_budget_and_hands_every_message_over(monkeypatch):
    source = fixture('wbag')
    expected = mcap_by_topic(source)
    monkeypatch.setattr(Prefetch, 'AHEAD_BYTES', 2048)
    monkeypatch.setattr(Prefetch, 'BATCH', 8)
    prefetch = Prefetch(source, list(expected), 0, 2 ** 63 - 1)
    try:
        prefetch.wait_ready()
        held = [prefetch._held]
        got = {}
        log_times = []
        for message in prefetch:
            got.setdefault(message.topic, []).append(message.data)
            log_times.append(message.log_time)
            held.append(prefetch._held)
    finally:
        prefetch.close()
    assert got == expected
    assert log_times == sorted(log_times)
    # Full before the clock starts, never more than the budget plus the batch that filled it.
    biggest_batch = 8 * max(len(data) for messages in expected.values() for data in messages)
    assert 2048 - biggest_batch <= held[0] and max(held) <= 2048 + biggest_batch


def test_closing_the_read_ahead_stops_a_reader_waiting_for_room(monkeypatch):
    monkeypatch.setattr(Prefetch, 'AHEAD_BYTES', 1)
    prefetch = Prefetch(fixture('wbag'), None, 0, 2 ** 63 - 1)
    prefetch.wait_ready()
    prefetch.close()
    assert not prefetch._thread.is_alive()


def test_a_split_rosbags_bag_plays_as_one(context, domain_id, tmp_path):
    # Three files written by rosbags, overlapping in log time; /probe's type is installed
    # nowhere, so it cannot be published: named and left out.
    parts, written = [], []
    for number, offset in enumerate((0, 1_000_000, 2_000_000)):
        parts.append(tmp_path / f'part{number}')
        written += write_rosbags_bag(parts[-1], steps=40, time_offset=offset, every=3)
    source = merge_into_split_bag(parts, tmp_path / 'split')
    expected = {}
    for topic, _, data in sorted(written, key=lambda entry: entry[1]):
        if topic != '/probe':
            expected.setdefault(topic, []).append(data)
    with listener(context, 'rosbags_listener') as (node, executor):
        received = {topic: [] for topic in expected}
        for topic in expected:
            kind = message_class(TYPES[topic])
            node.create_subscription(kind, topic, received[topic].append, KEEP_ALL, raw=True)
        count = sum(map(len, expected.values()))
        with playing(domain_id, source, '--wait-for-subscribers',
                     '--exclude-topics', '/probe') as player:
            spin_until(executor, lambda: sum(map(len, received.values())) >= count,
                       f'the {count} messages of the split rosbags bag', player)
            out, err = player.communicate(timeout=TIMEOUT)
    assert player.returncode == 0, err
    assert f'played {count} messages on 4 topics' in out
    for topic, messages in expected.items():
        assert len(received[topic]) == len(messages), topic
        for got, stored in zip(received[topic], messages):
            assert got[:len(stored)] == stored and got[len(stored):] == bytes(-len(stored) % 4)


def test_a_topic_whose_type_is_not_installed_is_named_and_left_out(tmp_path, capsys):
    write_rosbags_bag(tmp_path / 'probe', steps=3)
    from pendulum3d_ros.ros.player import Player, PlayOptions
    player = Player(tmp_path / 'probe', PlayOptions())
    assert sorted(player.types) == ['/active_controller', '/s', '/torque', '/x1']
    assert 'not playing /probe: message type pendulum_probe_msgs/msg/Probe is not installed' in (
        capsys.readouterr().err)


def test_a_use_sim_time_node_follows_the_clock(context, domain_id):
    source = fixture('talker')
    with open(source / 'talker.mcap', 'rb') as stream:
        stats = make_reader(stream).get_summary().statistics
    start, end = stats.message_start_time, stats.message_end_time
    with listener(context, 'sim_time_listener', parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, True)]) as (node, executor):
        seen, renamed = [], []
        node.create_timer(0.005, lambda: seen.append(node.get_clock().now().nanoseconds),
                          clock=rclpy.clock.Clock(clock_type=rclpy.clock.ClockType.STEADY_TIME))
        node.create_subscription(String, '/renamed', renamed.append, KEEP_ALL)
        with playing(domain_id, source, '--clock', '100', '--rate', '4', '--topics',
                     '/topic', '--remap', '/topic:=/renamed', '--wait-for-subscribers') as player:
            spin_until(executor, lambda: player.poll() is not None, 'the playback to end')
            spin_until(executor, lambda: len(renamed) == 10, 'the ten /topic messages as /renamed')
            out, err = player.communicate()
    assert player.returncode == 0, err
    followed = [ns for ns in seen if ns > 0]
    # Sim time: the bag's 2020 times, not the wall's; moving forward only, tick by tick.
    assert len(set(followed)) > 5
    assert all(start <= ns <= end for ns in followed), (start, end, followed)
    assert followed == sorted(followed)
    assert [m.data for m in renamed] == [f'Hello, world! {i}' for i in range(10)]


def test_sigint_ends_a_looping_playback_cleanly(context, domain_id):
    with listener(context, 'loop_listener') as (node, executor):
        received = []
        node.create_subscription(String, '/topic', received.append, KEEP_ALL)
        with playing(domain_id, fixture('talker'), '--loop', '--rate', '10',
                     '--topics', '/topic', '--wait-for-subscribers') as player:
            spin_until(executor, lambda: len(received) > 12, 'the second loop', player)
            player.send_signal(signal.SIGINT)
            out, err = player.communicate(timeout=TIMEOUT)
    assert player.returncode == 0, err
    lines = out.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('played ') and 'interrupted' in lines[0]
    assert 'loops' in lines[0]


@pytest.mark.parametrize(('args', 'message'), [
    (['{missing}'], 'no bag at'),
    (['{talker}', '--topics', '/nope'], 'holds no topic /nope'),
    (['{talker}', '--remap', '/topic'], "--remap '/topic' is not OLD:=NEW"),
    (['{talker}', '--remap', '/nope:=/x'], 'the bag holds no topic /nope'),
    (['{talker}', '--remap', '/topic:=a b'], "'a b' is not a topic name"),
    (['{talker}', '--start-offset', '99'], '--start-offset 99 s is past the end'),
    (['{cdr_test}'], 'no topic selected whose type is installed'),
], ids=['missing-bag', 'topic', 'remap-form', 'remap-topic', 'remap-name', 'offset',
        'types-not-installed'])
def test_bad_input_is_named(tmp_path, capsys, args, message):
    # In this process: the player refuses before it starts a node.
    names = {'missing': tmp_path / 'missing', 'talker': fixture('talker'),
             'cdr_test': fixture('cdr_test')}
    assert cli_main(['bag', 'play', *[a.format(**names) for a in args]]) == 2
    error = capsys.readouterr().err
    assert 'pendulum3d: error: ' in error and message in error, error
