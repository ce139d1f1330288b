"""
The `recorder` node in its own process, recording real publishers over loopback DDS.

The publishers live in this test process (a private rclpy context); the recorder runs as
``python -m pendulum3d_ros.ros.nodes.recorder --ros-args -p output:=...``. Every test waits for
the recorder's subscriptions to match before publishing and for the publishers' messages to
be acknowledged before signalling it. What the bag holds is decoded by ``mcap_ros2`` and
``rosbags`` and compared with what was published.
"""

from pathlib import Path
import signal
import time

from helpers.bags import (assert_metadata_matches_file, make_message, messages_of_complete_chunks,
                          rosbags_messages, stamp_ns, TOPICS)
from helpers.processes import claim_domains
from helpers.recorder import (DATA_QOS, publisher_node, recorder_environment, RecorderProcess,
                              TIMEOUT, wait_acked, wait_matched, wait_until)
from mcap_ros2.reader import read_ros2_messages
from pendulum3d_ros import bag
from pendulum3d_ros.bag.layout import LAYOUT_NAME, layout_text
from pendulum3d_ros.ros import final_report
from pendulum3d_ros.ros.msg_convert import message_class
import pytest
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy


DOMAIN_ID = claim_domains()
# The latched topic: reliable + transient local, as the controller publishes it.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
SIM_TIME_NS = 100_500_000_000


@pytest.fixture
def ros_env(monkeypatch):
    """Return the environment for the recorder process; apply it to this process too."""
    return recorder_environment(DOMAIN_ID, monkeypatch)


@pytest.fixture
def node(ros_env):
    """Return a publisher node in a private context of this process."""
    with publisher_node('bag_test_publisher') as publisher:
        yield publisher


@pytest.fixture
def recorders():
    started = []
    yield started
    for recorder in started:
        recorder.close()


def start_recorder(recorders, env, tmp_path, *parameters, name='run') -> RecorderProcess:
    recorder = RecorderProcess(env, tmp_path / name, tmp_path / f'{name}.log', *parameters)
    recorders.append(recorder)
    return recorder


def publish(publishers: dict, count: int, first: int = 0) -> dict:
    """Publish ``count`` messages on each topic; return full topic -> messages."""
    sent = {}
    for i in range(first, first + count):
        for topic, publisher in publishers.items():
            msg = make_message(_full(topic), i)
            publisher.publish(msg)
            sent.setdefault(_full(topic), []).append(msg)
        time.sleep(0.0005)
    return sent


def _full(topic: str) -> str:
    return topic if topic.startswith('/') else '/' + topic


def _message_class(topic: str):
    return message_class(TOPICS[_full(topic)])


def decoded_by_topic(bag_dir: Path) -> dict:
    """Return topic -> [(flat message, log time, publish time)] as mcap_ros2 decodes them."""
    out = {}
    for message in read_ros2_messages(str(bag.find_mcap(bag_dir))):
        out.setdefault(message.channel.topic, []).append(
            (bag.flatten(message.ros_msg), message.log_time_ns, message.publish_time_ns))
    return out


def assert_bag_holds(bag_dir: Path, sent: dict) -> dict:
    """Check that both readers find exactly ``sent`` (topic -> messages) in the bag."""
    decoded = decoded_by_topic(bag_dir)
    assert set(decoded) == set(sent)
    for topic, messages in sent.items():
        assert [flat for flat, _, _ in decoded[topic]] == [bag.flatten(m) for m in messages]
        for (_, log_time, publish_time), msg in zip(decoded[topic], messages):
            if bag.has_leading_stamp(TOPICS[topic]):
                assert publish_time == stamp_ns(msg)
            else:
                assert publish_time == log_time
    others, counts = rosbags_messages(bag_dir)
    assert counts == {topic: len(messages) for topic, messages in sent.items()}
    for topic, messages in sent.items():
        assert [bag.flatten(m) for t, m, _ in others if t == topic] == [
            bag.flatten(m) for m in messages]
    return decoded


@pytest.mark.parametrize(('signum', 'sim_time'), [
    (signal.SIGINT, False),
    (signal.SIGTERM, True),
], ids=['SIGINT', 'SIGTERM-sim-time'])
def test_signal_mid_run_leaves_a_complete_bag(node, ros_env, tmp_path, recorders, signum,
                                              sim_time):
    latched = node.create_publisher(_message_class('active_controller'), 'active_controller',
                                    LATCHED_QOS)
    controller = make_message('/active_controller', 0)
    latched.publish(controller)  # before the recorder exists: it must still get it
    publishers = {topic: node.create_publisher(_message_class(topic), topic, DATA_QOS)
                  for topic in ('state', 'x1', 'command', '/clock')}
    # Nothing reaches the disk before the signal: close() must write all of it.
    recorder = start_recorder(recorders, ros_env, tmp_path, 'flush_period:=60.0',
                              f'use_sim_time:={str(sim_time).lower()}')
    # With sim time the node's own clock subscription is a second subscriber of /clock.
    wait_matched(dict(publishers, active_controller=latched), recorder,
                 minimum={'/clock': 2 if sim_time else 1})
    publishers['torque'] = node.create_publisher(_message_class('torque'), 'torque', DATA_QOS)
    wait_matched({'torque': publishers['torque']}, recorder)  # a topic that came later
    sent = {}
    if sim_time:
        clock = make_message('/clock', 0)
        clock.clock.sec, clock.clock.nanosec = divmod(SIM_TIME_NS, 1_000_000_000)
        for _ in range(5):  # the node's clock subscription is best effort
            publishers['/clock'].publish(clock)
            time.sleep(0.1)
        sent['/clock'] = [clock] * 5
        data = {t: p for t, p in publishers.items() if t != '/clock'}
    else:
        data = publishers
    wall_start = time.time_ns()
    for topic, messages in publish(data, 50).items():
        sent.setdefault(topic, []).extend(messages)
    wait_acked(publishers)
    time.sleep(1.0)  # acknowledged means in the recorder's reader; let its loop take them
    wall_end = time.time_ns()
    assert recorder.alive()
    assert recorder.stop(signum) == 0, recorder.text()
    sent['/active_controller'] = [controller]

    bag_dir = recorder.output
    assert sorted(p.name for p in bag_dir.iterdir()) == ['metadata.yaml',
                                                         'pendulum3d.foxglove.json',
                                                         'run_0.mcap']
    assert (bag_dir / LAYOUT_NAME).read_text() == layout_text()
    metadata = assert_metadata_matches_file(bag_dir)
    assert metadata['message_count'] == sum(len(m) for m in sent.values())
    decoded = assert_bag_holds(bag_dir, sent)
    for topic in ('/state', '/x1', '/torque', '/command'):
        log_times = [log_time for _, log_time, _ in decoded[topic]]
        if sim_time:
            assert log_times == [SIM_TIME_NS] * len(log_times), topic
        else:
            assert all(wall_start <= t <= wall_end for t in log_times), topic
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in metadata['topics_with_message_count']}
    assert [(p['reliability'], p['durability']) for p in qos['/active_controller']] == [
        ('reliable', 'transient_local')]
    assert [(p['reliability'], p['durability']) for p in qos['/state']] == [
        ('reliable', 'volatile')]
    assert 'recording /active_controller [std_msgs/msg/String] reliable, transient_local' in (
        recorder.text())
    assert f'wrote {metadata["message_count"]} messages on 6 topics' in recorder.text()


def test_sigkill_then_reindex_keeps_every_complete_chunk(node, ros_env, tmp_path, recorders):
    publishers = {topic: node.create_publisher(_message_class(topic), topic, DATA_QOS)
                  for topic in ('state', 'x1')}
    recorder = start_recorder(recorders, ros_env, tmp_path, 'flush_period:=0.2',
                              'compression:=zstd')
    wait_matched(publishers, recorder)
    first = publish(publishers, 40)
    wait_acked(publishers)
    mcap_path = recorder.output / 'run_0.mcap'
    wait_until(lambda: len(list(bag.read_messages(mcap_path))) == 80,
               'the first 80 messages to reach the disk', recorder)
    publish(publishers, 40, first=40)
    recorder.process.kill()
    recorder.process.wait(TIMEOUT)
    assert recorder.process.returncode == -signal.SIGKILL

    assert not (recorder.output / 'metadata.yaml').exists()
    killed = mcap_path.read_bytes()
    kept = messages_of_complete_chunks(killed)
    assert len(kept) >= 80
    bag.reindex(recorder.output)
    metadata = assert_metadata_matches_file(recorder.output)
    assert metadata['message_count'] == len(kept)
    assert [(m.log_time, m.data) for m in bag.read_messages(recorder.output)] == sorted(kept)
    decoded = decoded_by_topic(recorder.output)
    for topic, messages in first.items():
        assert [flat for flat, _, _ in decoded[topic][:40]] == [bag.flatten(m) for m in messages]
    _, counts = rosbags_messages(recorder.output)
    assert sum(counts.values()) == len(kept)


def test_what_a_stopped_recorder_misses_is_counted_exactly(node, ros_env, tmp_path, recorders):
    # A publisher that keeps its last 10 only, as the set's keep their last 100: what the
    # stopped recorder has not received by then is gone, and must be counted, not silent.
    shallow = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
    publishers = {'x1': node.create_publisher(_message_class('x1'), 'x1', shallow)}
    recorder = start_recorder(recorders, ros_env, tmp_path, 'flush_period:=0.2')
    wait_matched(publishers, recorder)
    publish(publishers, 20)
    wait_acked(publishers)
    recorder.process.send_signal(signal.SIGSTOP)
    try:
        publish(publishers, 5000, first=20)
        time.sleep(0.5)
    finally:
        recorder.process.send_signal(signal.SIGCONT)
    publish(publishers, 20, first=5020)
    wait_acked(publishers)
    assert recorder.stop(signal.SIGINT) == 0
    # In receive order: resent and newer messages interleave after SIGCONT.
    recorded = [flat['vector.x'] for flat, _, _ in decoded_by_topic(recorder.output)['/x1']]
    lost = final_report.read(recorder.reports)['recorder'].lost.get('/x1', 0)
    assert lost > 0, 'the stopped recorder lost nothing: the test did not test'
    assert len(recorded) + lost == 5040, (len(recorded), lost)
    sent = [bag.flatten(make_message('/x1', i))['vector.x'] for i in range(5040)]
    assert len(set(recorded)) == len(recorded) and set(recorded) <= set(sent)
    assert set(sent[:20] + sent[-1:]) <= set(recorded)     # before the stop; the last
    assert f'messages of /x1 lost ({lost} in all)' in recorder.text()


def test_existing_output_is_refused(ros_env, tmp_path, recorders):
    (tmp_path / 'run').mkdir()
    (tmp_path / 'run' / 'notes.txt').write_text('keep')
    recorder = start_recorder(recorders, ros_env, tmp_path)
    assert recorder.process.wait(TIMEOUT) == 2
    assert 'already exists; refusing to overwrite' in recorder.text()
    assert [p.name for p in (tmp_path / 'run').iterdir()] == ['notes.txt']


def test_topics_and_pattern_select_what_is_recorded(node, ros_env, tmp_path, recorders):
    publishers = {topic: node.create_publisher(_message_class(topic), topic, DATA_QOS)
                  for topic in ('state', 'x1', 'torque')}
    recorder = start_recorder(recorders, ros_env, tmp_path, 'topics:=[x1]',
                              'topic_pattern:=^/sta')
    wait_matched({t: publishers[t] for t in ('state', 'x1')}, recorder)
    sent = publish(publishers, 5)
    wait_acked({t: publishers[t] for t in ('state', 'x1')})
    time.sleep(0.5)
    assert publishers['torque'].get_subscription_count() == 0
    assert recorder.stop(signal.SIGINT) == 0, recorder.text()
    del sent['/torque']
    assert_bag_holds(recorder.output, sent)


def test_a_best_effort_publisher_joining_is_recorded_after_a_resubscription(
        node, ros_env, tmp_path, recorders):
    """The reader is made again with weaker QoS: the recorder lives on, nothing after is lost."""
    reliable = node.create_publisher(_message_class('x1'), 'x1', DATA_QOS)
    recorder = start_recorder(recorders, ros_env, tmp_path, 'topics:=[x1]')
    wait_matched({'x1': reliable}, recorder)
    publish({'x1': reliable}, 5)
    wait_acked({'x1': reliable})
    weak = node.create_publisher(_message_class('x1'), 'x1', QoSProfile(
        depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    wait_until(lambda: 'subscribing again' in recorder.text(), 'the resubscription', recorder)
    wait_until(lambda: weak.get_subscription_count() >= 1, 'the weak publisher matched',
               recorder)
    time.sleep(0.5)
    for i in range(5, 10):
        weak.publish(make_message('/x1', i))
        time.sleep(0.02)
    time.sleep(1.0)
    assert recorder.alive(), recorder.text()
    assert recorder.stop(signal.SIGINT) == 0, recorder.text()
    assert 'Traceback' not in recorder.text(), recorder.text()
    report = final_report.read(recorder.reports)['recorder']
    assert report.resubscribed == 1, report
    recorded = [flat['vector.x'] for flat, _, _ in decoded_by_topic(recorder.output)['/x1']]
    assert recorded[-5:] == [bag.flatten(make_message('/x1', i))['vector.x'] for i in range(5, 10)]
