"""Bags of another writer (rosbags, its type store), and split bags made of them."""

import shutil

import numpy as np
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import get_types_from_msg
from rosbags.typesys import get_typestore
from rosbags.typesys import Stores
import yaml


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
