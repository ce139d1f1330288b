"""Bags of the product's messages: written with `bag`, read back independently of it."""

import io
from pathlib import Path
import struct

from geometry_msgs.msg import TransformStamped
from geometry_msgs.msg import Twist
from geometry_msgs.msg import Vector3Stamped
from geometry_msgs.msg import WrenchStamped
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from nav_msgs.msg import Odometry
from pendulum3d_ros import bag
from pendulum3d_ros.ros.msg_convert import torque_bytes, vector_bytes
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.typesys import get_types_from_msg
from rosbags.typesys import get_typestore
from rosbags.typesys import Stores
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory
from trajectory_msgs.msg import MultiDOFJointTrajectoryPoint
import yaml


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


def rosbags_raw(bag_dir, check_total=False):
    """
    Return [(topic, log time, bytes)] and {topic: count} as rosbags reads a bag.

    With `check_total`, the total of the bag's metadata must be the count of messages read.
    """
    with RosbagsReader(bag_dir) as reader:
        messages = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        counts = {}
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
        if check_total:
            assert reader.message_count == len(messages)
    return messages, counts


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
