"""Helpers several test modules share: domains, load, bags, and the set's processes."""

import contextlib
import fcntl
import io
from pathlib import Path
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time

from geometry_msgs.msg import TransformStamped
from geometry_msgs.msg import Twist
from geometry_msgs.msg import Vector3Stamped
from geometry_msgs.msg import WrenchStamped
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from nav_msgs.msg import Odometry
import numpy as np
from pendulum3d_ros import bag
from pendulum3d_ros.core.simulation import dt_nanoseconds
from pendulum3d_ros.core.simulation import simulate
from pendulum3d_ros.core.summary import RunSummary, SETTLE_TOL
from pendulum3d_ros.ros import final_report
from pendulum3d_ros.ros.environment import executable
from pendulum3d_ros.ros.msg_convert import torque_bytes, vector_bytes
from pendulum3d_ros.ros.processes import node_pids
import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy
from rclpy.qos import HistoryPolicy
from rclpy.qos import QoSProfile
from rclpy.qos import ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import get_types_from_msg
from rosbags.typesys import get_typestore
from rosbags.typesys import Stores
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint
import yaml

#: What rcl prints when a node logs after its context was shut down.
ROSOUT_COMPLAINT = 'Failed to publish log message to rosout'


@contextlib.contextmanager
def busy_processes(n: int):
    """Run `n` processes that only burn CPU (the ordinary load of a shared machine)."""
    procs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
             for _ in range(n)]
    try:
        yield procs
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


# A domain is claimed with a lock file held until this test session ends, so that parallel
# sessions (or a CI run beside a developer's) never share one. 0 is left to users; Fast DDS
# takes ids up to 232.
_LOCKS = Path(tempfile.gettempdir()) / 'pendulum3d-test-domains'
_DOMAINS = range(1, 233)
_held = {}


def claim_domains(count: int = 1) -> int:
    """Claim `count` consecutive free domains for this session; return the first."""
    _LOCKS.mkdir(exist_ok=True)
    for first in _DOMAINS[:len(_DOMAINS) - count + 1]:
        claimed = []
        for domain in range(first, first + count):
            if domain in _held:
                break
            handle = open(_LOCKS / f'{domain}.lock', 'a')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                break
            claimed.append((domain, handle))
        if len(claimed) == count:
            _held.update(claimed)
            return first
        for _, handle in claimed:
            handle.close()              # releases its lock
    raise RuntimeError(f'no {count} free ROS domains left in {_DOMAINS} (see {_LOCKS})')


def exit_code(proc, log_path, timeout: float) -> int:
    """
    Return `proc`'s exit code once it ends within `timeout` s; else fail with where it hung.

    A node that hangs is sent SIGUSR1 (node_process.stack_dumps.DUMP_SIGNAL: every thread's stack
    to its log), killed, and the tail of its log is the failure's message.
    """
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        proc.kill()
        proc.wait()
        raise AssertionError(f'{proc.args[0]} still running {timeout:g} s after the signal; '
                             f'its log:\n{Path(log_path).read_text()[-6000:]}') from None


def run_keeping_samples(scenario: str = 'upright', *, progress=False, during=None, **fields):
    """Run RunSpec(scenario, **fields) over DDS with a monitor that keeps every sample."""
    from pendulum3d_ros.ros.launch import run_node_set
    from pendulum3d_ros.ros.node_set import NodeSet
    nodes = NodeSet.load(scenario, monitor=True, monitor_samples=True, **fields)
    return run_node_set(nodes, progress=progress, during=during)


# --- bags of the product's messages, written and read back

# Topic -> type of the product's topics.
TOPICS = {
    '/state': 'nav_msgs/msg/Odometry',
    '/x1': 'geometry_msgs/msg/Vector3Stamped',
    '/torque': 'geometry_msgs/msg/WrenchStamped',
    '/command': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    '/active_controller': 'std_msgs/msg/String',
    '/clock': 'rosgraph_msgs/msg/Clock',
}


LATCHED = bag.qos_profile_dict(history='unknown', depth=0, durability='transient_local')


VOLATILE = bag.qos_profile_dict(history='unknown', depth=0)


STEP_NS = 1_000_000  # 1 kHz


def _stamp(msg, i: int) -> None:
    msg.header.stamp.sec = 3 + i // 1000
    msg.header.stamp.nanosec = (i % 1000) * 1_000_000 + 17
    msg.header.frame_id = 'body'


def make_message(topic: str, i: int):
    """Return the i-th message of a product topic, with values distinct per field and index."""
    if topic == '/state':
        msg = Odometry()
        _stamp(msg, i)
        msg.child_frame_id = 'pendulum'
        msg.pose.pose.orientation.w = 1.0 - 1e-3 * i
        msg.pose.pose.orientation.x = 0.25 + i
        msg.pose.pose.position.z = -0.22
        msg.pose.covariance[7] = 1.5 * i
        msg.twist.twist.angular.y = -2.5 * i + 0.125
        msg.twist.covariance[35] = 1e-9 * i
        return msg
    if topic == '/x1':
        msg = Vector3Stamped()
        _stamp(msg, i)
        msg.vector.x, msg.vector.y, msg.vector.z = 0.1 * i, -1.0 / (i + 3), 1e300
        return msg
    if topic == '/torque':
        msg = WrenchStamped()
        _stamp(msg, i)
        msg.wrench.torque.x = 0.1 * i
        msg.wrench.force.z = -3.0
        return msg
    if topic == '/command':
        msg = MultiDOFJointTrajectory()
        _stamp(msg, i)
        msg.joint_names = ['attitude', f'j{i}']
        point = MultiDOFJointTrajectoryPoint()
        transform = TransformStamped().transform
        transform.rotation.x = 0.5 + i
        transform.rotation.w = 0.75
        point.transforms = [transform]
        twist = Twist()
        twist.angular.z = 2.0 * i
        point.velocities = [twist]
        point.accelerations = [Twist(), twist]
        point.time_from_start.nanosec = 1000 * i
        msg.points = [point]
        return msg
    if topic == '/active_controller':
        return String(data=f'gptsmc {i} ünïcode')
    if topic == '/clock':
        msg = Clock()
        msg.clock.sec = i // 1000
        msg.clock.nanosec = (i % 1000) * 1_000_000
        return msg
    raise KeyError(topic)


def stamp_ns(msg) -> int:
    """Return the stamp the recorder takes as publish time."""
    stamp = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def write_bag(path, count=20, **options):
    """
    Write ``count`` messages per topic (one message on /active_controller); return them.

    :returns: list of (topic, message, data, log_time, publish_time) in write order.
    """
    written = []
    with bag.BagWriter(path, **options) as writer:
        for topic, type_name in TOPICS.items():
            offered = LATCHED if topic == '/active_controller' else VOLATILE
            writer.add_topic(topic, type_name, bag.dump_qos_profiles([offered]), '')
        for i in range(count):
            for topic in TOPICS:
                if topic == '/active_controller' and i:
                    continue
                msg = make_message(topic, i)
                data = serialize_message(msg)
                log_time = 1_000_000_000_000 + i * STEP_NS + len(written)
                publish_time = stamp_ns(msg) if topic != '/active_controller' else log_time
                writer.write(topic, data, log_time, publish_time)
                written.append((topic, msg, data, log_time, publish_time))
    return written


def write_decaying_run(path, steps: int, ratio: float, T_c: str) -> Path:
    """
    Write a bag of `steps` control steps for `bag metrics`; return `path`.

    /x1, /s and /torque decay by `ratio` a step (dt 1 ms); the custom_data is an upright GPTSMC
    run's, with `T_c`.
    """
    qos = bag.dump_qos_profiles([bag.qos_profile_dict(history='keep_last', depth=10)])
    with bag.BagWriter(path, custom_data={'scenario': 'upright', 'controller': 'gptsmc',
                                          'dt': '0.001', 'T_c': T_c}) as writer:
        for name in ('x1', 's'):
            writer.add_topic(f'/{name}', 'geometry_msgs/msg/Vector3Stamped', qos)
        writer.add_topic('/torque', 'geometry_msgs/msg/WrenchStamped', qos)
        for k in range(steps):
            ns, decay = k * 1_000_000, ratio ** k
            writer.write('/x1', vector_bytes(ns, (0.1 * decay, 0.0, 0.0)), ns + 1, ns)
            writer.write('/s', vector_bytes(ns, (decay, 0.0, 0.0)), ns + 1, ns)
            writer.write('/torque', torque_bytes(ns, (-decay, 0.0, 0.0)), ns + 1, ns)
    return path


def rosbags_messages(bag_dir):
    """Decode a bag with rosbags: its reader and a type store built from the bag's schemas."""
    typestore = get_typestore(Stores.EMPTY)
    out = []
    with RosbagsReader(bag_dir) as reader:
        for connection in reader.connections:
            typestore.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        counts = {c.topic: c.msgcount for c in reader.connections}
        for connection, log_time, raw in reader.messages():
            out.append((connection.topic, typestore.deserialize_cdr(raw, connection.msgtype),
                        log_time))
    return out, counts


def load_metadata(bag_dir: Path) -> dict:
    document = yaml.safe_load((bag_dir / 'metadata.yaml').read_text(encoding='utf-8'))
    return document['rosbag2_bagfile_information']


def assert_metadata_matches_file(bag_dir: Path) -> dict:
    """Check metadata.yaml (every key rosbag2 writes) against the MCAP file's statistics."""
    metadata = load_metadata(bag_dir)
    assert list(metadata) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro']
    assert metadata['version'] == 9
    assert metadata['storage_identifier'] == 'mcap'
    mcap_name = f'{bag_dir.name}_0.mcap'
    assert metadata['relative_file_paths'] == [mcap_name]
    with open(bag_dir / mcap_name, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        header = reader.get_header()
        rosbag2_records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
    stats = summary.statistics
    assert header.profile == 'ros2'
    assert metadata['message_count'] == stats.message_count
    start = stats.message_start_time if stats.message_count else 0
    end = stats.message_end_time if stats.message_count else 0
    assert metadata['starting_time'] == {'nanoseconds_since_epoch': start}
    assert metadata['duration'] == {'nanoseconds': end - start}
    assert metadata['files'] == [{
        'path': mcap_name, 'starting_time': {'nanoseconds_since_epoch': start},
        'duration': {'nanoseconds': end - start}, 'message_count': stats.message_count}]
    by_topic = {c.topic: (c, summary.schemas[c.schema_id]) for c in summary.channels.values()}
    counts = {summary.channels[cid].topic: n for cid, n in stats.channel_message_counts.items()}
    assert len(metadata['topics_with_message_count']) == len(by_topic)
    for entry in metadata['topics_with_message_count']:
        topic = entry['topic_metadata']
        channel, schema = by_topic[topic['name']]
        assert list(topic) == ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                               'type_description_hash']
        assert entry['message_count'] == counts.get(topic['name'], 0)
        assert topic['type'] == schema.name
        assert schema.encoding == 'ros2msg'
        assert schema.data.decode() == bag.message_definition(schema.name)
        assert topic['serialization_format'] == channel.message_encoding == 'cdr'
        assert topic['offered_qos_profiles'] == yaml.safe_load(
            channel.metadata['offered_qos_profiles'])
        assert topic['type_description_hash'] == channel.metadata['topic_type_hash']
        assert topic['type_description_hash'] == bag.installed_type_hash(schema.name)
        assert topic['type_description_hash'].startswith('RIHS01_')
    assert len(rosbag2_records) == 1
    assert yaml.safe_load(rosbag2_records[0].metadata['serialized_metadata']) == metadata
    return metadata


def messages_of_complete_chunks(data: bytes) -> list:
    """Independently of `bag`: the messages mcap's StreamReader yields before the damage."""
    out = []
    reader = StreamReader(io.BytesIO(data), validate_crcs=True)
    try:
        for record in reader.records:
            if isinstance(record, Message):
                out.append((record.log_time, record.data))
    except (EOFError, ValueError, struct.error, McapError):
        pass  # the cut or damaged record: everything before it was yielded
    return out


# --- bags of another writer (rosbags), split bags

PROBE = 'pendulum_probe_msgs/msg/Probe'


PROBE_MSG = """\
std_msgs/Header header
float64[3] gains
string label
int32[] counts
geometry_msgs/Vector3 axis
"""


VECTOR = 'geometry_msgs/msg/Vector3Stamped'


WRENCH = 'geometry_msgs/msg/WrenchStamped'


STRING = 'std_msgs/msg/String'


START_NS = 1_700_000_000_000_000_000


def typestore():
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(PROBE_MSG, PROBE))
    return store


def _header(store, ns: int):
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    return Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
                  frame_id='body')


def probe(store, ns: int, i: int):
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    return store.types[PROBE](
        header=_header(store, ns), gains=np.array([0.5 * i, -1.0, 1e-9 * i]),
        label=f'probe {i} ü', counts=np.array(list(range(i % 4)), dtype=np.int32),
        axis=Vector3(x=1.0, y=2.0 * i, z=-3.0))


def vector(store, ns: int, v):
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    return store.types[VECTOR](header=_header(store, ns),
                               vector=Vector3(x=v[0], y=v[1], z=v[2]))


def wrench(store, ns: int, u):
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    return store.types[WRENCH](header=_header(store, ns), wrench=store.types[
        'geometry_msgs/msg/Wrench'](force=Vector3(x=0.0, y=0.0, z=-1.0),
                                    torque=Vector3(x=u[0], y=u[1], z=u[2])))


def run_series(steps: int):
    """Return {topic: [(type, ns, message factory args)]}: x1, s, torque per 1 ms step."""
    out = []
    for k in range(steps):
        ns = k * 1_000_000
        x1 = (0.3 * 0.99 ** k, -0.2 * 0.98 ** k, 1e-4 * (k % 7))
        s = (1e-3 * ((k * 37) % 11 - 5), 2e-4 * (k % 3), -1e-4)
        u = (10.0 * ((k * 13) % 5 - 2), 0.5 * k, -2.0)
        out.append((ns, x1, s, u))
    return out


def write_rosbags_bag(path, steps=50, time_offset=0, every=1):
    """
    Write a bag with rosbags: /x1, /s, /torque, /probe (the custom type), /active_controller.

    Log time START_NS + offset + k * every ms (+ a topic offset); stamps k ms.

    :returns: the list of (topic, log time, raw bytes) written.
    """
    store = typestore()
    written = []
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {
            '/x1': writer.add_connection('/x1', VECTOR, typestore=store),
            '/s': writer.add_connection('/s', VECTOR, typestore=store),
            '/torque': writer.add_connection('/torque', WRENCH, typestore=store),
            '/probe': writer.add_connection('/probe', PROBE, typestore=store),
            '/active_controller': writer.add_connection('/active_controller', STRING,
                                                        typestore=store),
        }

        def put(topic, log_time, msg, msgtype):
            data = store.serialize_cdr(msg, msgtype)
            writer.write(connections[topic], log_time, data)
            written.append((topic, log_time, bytes(data)))

        for k, (ns, x1, s, u) in enumerate(run_series(steps)):
            log = START_NS + time_offset + k * every * 1_000_000
            if k == 0:
                put('/active_controller', log, store.types[STRING](data='gsmc'), STRING)
            put('/x1', log + 1, vector(store, ns, x1), VECTOR)
            put('/s', log + 2, vector(store, ns, s), VECTOR)
            put('/torque', log + 3, wrench(store, ns, u), WRENCH)
            put('/probe', log + 4, probe(store, ns, k), PROBE)
    return written


def merge_into_split_bag(parts, target):
    """
    Make one split bag of rosbags bags, as `ros2 bag record --max-bag-size` leaves one.

    The files become TARGET_0.mcap, TARGET_1.mcap ...; metadata.yaml lists them all (counts
    and times summed), in rosbag2's form.
    """
    target.mkdir()
    infos = []
    for number, part in enumerate(parts):
        name = f'{target.name}_{number}.mcap'
        shutil.move(str(part / f'{part.name}.mcap'), str(target / name))
        info = yaml.safe_load((part / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        infos.append((name, info))
    merged = dict(infos[0][1])
    starts = [i['starting_time']['nanoseconds_since_epoch'] for _, i in infos]
    ends = [i['starting_time']['nanoseconds_since_epoch'] + i['duration']['nanoseconds']
            for _, i in infos]
    merged['starting_time'] = {'nanoseconds_since_epoch': min(starts)}
    merged['duration'] = {'nanoseconds': max(ends) - min(starts)}
    merged['message_count'] = sum(i['message_count'] for _, i in infos)
    merged['relative_file_paths'] = [name for name, _ in infos]
    merged['files'] = [{'path': name, 'starting_time': i['starting_time'],
                        'duration': i['duration'], 'message_count': i['message_count']}
                       for name, i in infos]
    topics = {}
    for _, info in infos:
        for entry in info['topics_with_message_count']:
            name = entry['topic_metadata']['name']
            if name in topics:
                topics[name]['message_count'] += entry['message_count']
            else:
                topics[name] = dict(entry)
    merged['topics_with_message_count'] = list(topics.values())
    (target / 'metadata.yaml').write_text(
        yaml.safe_dump({'rosbag2_bagfile_information': merged}, sort_keys=False))
    return target


# --- `pendulum3d run` in a subprocess

def pendulum3d(*args, env, **kwargs):
    return subprocess.Popen([str(executable('pendulum3d')), *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


def wait_for_log(path: Path, text: str, timeout: float = 60.0) -> str:
    deadline = time.monotonic() + timeout
    while True:
        content = path.read_text() if path.exists() else ''
        if text in content:
            return content
        assert time.monotonic() < deadline, f'{text!r} not in {path}:\n{content}'
        time.sleep(0.1)


def node_pid(logs: Path, node: str) -> int:
    """Return the pid of `node` started by the run whose logs are in `logs`."""
    pids = node_pids(logs)
    assert node in pids, f'no {node} process of the run in {logs}: {pids}'
    return pids[node]


def finish(proc, timeout=120):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


# --- the recorder node in a subprocess

TIMEOUT = 20.0


# Reliable, and deep enough that no message is replaced before the recorder acknowledges it.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


#: A recorder's arguments leaving its own loop health (/diagnostics) out of the bag: the
#: tests of a recorder alone count what they sent.
WITHOUT_HEALTH = ('-p', 'exclude_topics:=[/rosout, /parameter_events, /diagnostics]')


class RecorderProcess:
    """The recorder in a subprocess, its log in a file."""

    def __init__(self, env, output: Path, log: Path, *parameters):
        self.output = output
        self.log = log
        command = [str(executable('recorder')), '--ros-args',
                   '-p', f'output:={output}', '-p', 'discovery_period:=0.1', *WITHOUT_HEALTH]
        for parameter in parameters:
            command += ['-p', parameter]
        self._log_stream = open(log, 'w')
        self.reports = final_report.clear(log.parent / f'{log.stem}-reports')
        env = {**env, final_report.REPORTS_ENV: str(self.reports)}
        self.process = subprocess.Popen(command, env=env, stdout=self._log_stream,
                                        stderr=subprocess.STDOUT)

    def text(self) -> str:
        return self.log.read_text()

    def alive(self) -> bool:
        return self.process.poll() is None

    def stop(self, signum) -> int:
        self.process.send_signal(signum)
        try:
            return self.process.wait(TIMEOUT)
        except subprocess.TimeoutExpired:
            self.process.kill()
            pytest.fail(f'recorder did not end on signal {signum}:\n{self.text()}')

    def close(self) -> None:
        if self.alive():
            self.process.kill()
            self.process.wait()
        self._log_stream.close()


def wait_until(predicate, what: str, recorder: RecorderProcess, timeout=TIMEOUT) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if not recorder.alive():
            pytest.fail(f'recorder exited ({recorder.process.returncode}) while waiting for '
                        f'{what}:\n{recorder.text()}')
        if time.monotonic() > deadline:
            pytest.fail(f'timed out waiting for {what}:\n{recorder.text()}')
        time.sleep(0.02)


def wait_matched(publishers: dict, recorder, minimum=None) -> None:
    for topic, publisher in publishers.items():
        needed = (minimum or {}).get(topic, 1)
        wait_until(lambda p=publisher, n=needed: p.get_subscription_count() >= n,
                   f'the recorder to subscribe to {topic}', recorder)


def wait_acked(publishers: dict) -> None:
    for topic, publisher in publishers.items():
        assert publisher.wait_for_all_acked(Duration(seconds=TIMEOUT)), topic


# --- the offline loop, for comparison

def offline_states(scenario, switches=None):
    result = simulate(scenario, switches=switches)
    dt_ns = dt_nanoseconds(scenario.dt)
    return {k * dt_ns: (p, w) for k, (p, w) in enumerate(zip(result.series.p, result.series.w))}


#: The metric keys of a run's summary, in order (`simulate --json`'s last columns).
METRIC_KEYS = ('settling_time_s', 'attitude_error_at_tc', 'final_attitude_error',
               'max_sliding_norm', 'peak_torque_norm', 'overshoot_pct', 'torque_tv_after_settle')
#: The keys of a run's whole summary, in order (`simulate --json`, `run --json`, `bag metrics`).
SUMMARY_KEYS = ('scenario', 'controller', 'integrator', 'dt', 'duration', 'laws', 'steps',
                'unjoined', 'wall_time_s') + METRIC_KEYS


def summarize_series(t, x1, s, u, T_c: float, settle_tol: float = SETTLE_TOL) -> dict:
    """Return the metrics of whole series: a `RunSummary` fed every sample."""
    summary = RunSummary(T_c, settle_tol)
    for sample in zip(t, x1, s, u):
        summary.add(*sample)
    return summary.metrics()
