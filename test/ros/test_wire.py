"""
The per-step topics' bytes against rclpy's own serializer, both ways, and rosbags' serializer.

`Template` computes its layout from the message definition; these tests check that what it
writes rclpy reads as the same message object and rosbags writes byte for byte (both write
zero padding), that what it reads from rclpy's bytes is what was set, or that it declines
bytes of another layout (which then go to rclpy), and that the fields sit where rclpy's
serializer puts them.
"""

import math
import random
import re
import struct
import subprocess
import sys

from geometry_msgs.msg import Vector3Stamped
import numpy as np
from pendulum3d_ros.core.attitude import mrp_to_quat
from pendulum3d_ros.core.error_dynamics import Command
from pendulum3d_ros.ros import cdr_templates, msg_convert
from pendulum3d_ros.ros.cdr_templates import Template
from pendulum3d_ros.ros.nodes import viz
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import get_typestore, Stores
from rosgraph_msgs.msg import Clock
from rosidl_parser.definition import AbstractNestedType, BasicType, NamespacedType
from sensor_msgs.msg import CompressedImage, Imu, JointState
from std_msgs.msg import ByteMultiArray, Float32MultiArray, MultiArrayDimension
from std_msgs.msg import MultiArrayLayout
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray, MeshFile, UVCoordinate

RANDOM = random.Random(20261214)
NS = 1_000_000_000
R_CM = (0.0, 0.0, 0.5)
STORE = get_typestore(Stores.ROS2_JAZZY)
_DTYPES = {'double': np.float64, 'float': np.float32, 'int8': np.int8, 'uint8': np.uint8,
           'int16': np.int16, 'uint16': np.uint16, 'int32': np.int32, 'uint32': np.uint32,
           'int64': np.int64, 'uint64': np.uint64, 'boolean': np.bool_, 'octet': np.uint8}
_STRUCT = {'double': 'd', 'float': 'f', 'int32': 'i', 'uint32': 'I'}
# Every template the nodes use, by a name for the test ids.
TEMPLATES = {'state': msg_convert.state_template, 'torque': msg_convert.torque_template,
             'vector body': lambda: msg_convert.vector_template('body'),
             'vector world': lambda: msg_convert.vector_template('world'),
             'clock': msg_convert.clock_template,
             'command 1': lambda: msg_convert.command_template(1),
             'command 10': lambda: msg_convert.command_template(10),
             'viz markers': lambda: viz.scene_template(R_CM), 'viz body': viz.body_template}


def vector_msg(ns: int, v, frame: str = 'body') -> Vector3Stamped:
    """Return the Vector3Stamped that `msg_convert.vector_bytes(ns, v, frame)` must serialize."""
    msg = Vector3Stamped()
    msg.header.stamp = msg_convert.ns_to_stamp(ns)
    msg.header.frame_id = frame
    msg.vector.x, msg.vector.y, msg.vector.z = v
    return msg


def rosbags_bytes(msg) -> bytes:
    """Return rosbags' CDR serialization of the rclpy message `msg` (its own type store)."""
    return bytes(STORE.serialize_cdr(_rosbags_message(msg), _type_name(type(msg))))


def _type_name(cls) -> str:
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def _rosbags_message(msg):
    cls = type(msg)
    return STORE.types[_type_name(cls)](**{
        name: _rosbags_value(getattr(msg, name), kind)
        for name, kind in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES)})


def _rosbags_value(value, kind):
    if isinstance(kind, NamespacedType):
        return _rosbags_message(value)
    if isinstance(kind, AbstractNestedType):
        inner = kind.value_type
        if isinstance(inner, BasicType):
            return np.array([v[0] if isinstance(v, bytes) else v for v in value],
                            dtype=_DTYPES[inner.typename])
        return [_rosbags_value(v, inner) for v in value]
    return value[0] if isinstance(value, bytes) else value


def random_ns():
    return RANDOM.randrange(0, 10 ** 6) * NS + RANDOM.randrange(NS)


def random_vec(scale=1.0):
    return tuple(RANDOM.uniform(-scale, scale) for _ in range(3))


def random_mrp():
    while True:
        p = random_vec()
        if sum(c * c for c in p) <= 1.0:
            return p


def random_commands():
    """Return (commands, dt_ns): 1 to 10 random commands a random step apart."""
    commands = [Command(p=random_mrp(), w=random_vec(), w_dot=random_vec())
                for _ in range(RANDOM.choice((1, 2, 10)))]
    return commands, RANDOM.choice((1, 10 ** 6, 3 * NS + 7))


@pytest.mark.parametrize('trial', range(20))
def test_rclpy_reads_each_per_step_message_as_the_message_object(trial):
    ns, p, w, u = random_ns(), random_mrp(), random_vec(5), random_vec(80)
    commands, dt_ns = random_commands()
    pairs = [
        (msg_convert.state_bytes(ns, p, w), msg_convert.state_to_msg(ns, p, w)),
        (msg_convert.torque_bytes(ns, u), msg_convert.torque_msg(ns, u)),
        (msg_convert.vector_bytes(ns, u), vector_msg(ns, u)),
        (msg_convert.vector_bytes(ns, p, 'world'), vector_msg(ns, p, 'world')),
        (msg_convert.command_bytes(ns, commands, dt_ns),
         msg_convert.command_to_msg(ns, commands, dt_ns)),
        (msg_convert.clock_bytes(ns), Clock(clock=msg_convert.ns_to_stamp(ns))),
    ]
    for data, msg in pairs:
        # rclpy leaves alignment padding as it finds it in memory, so its bytes may differ
        # there; what it reads back may not.
        assert len(data) == len(serialize_message(msg)), type(msg).__name__
        assert deserialize_message(data, type(msg)) == msg, type(msg).__name__


@pytest.mark.parametrize('trial', range(20))
def test_reading_rclpys_bytes_gives_the_values_back(trial):
    ns, p, w, u = random_ns(), random_mrp(), random_vec(5), random_vec(80)
    commands, dt_ns = random_commands()
    state = msg_convert.state_from_bytes(
        bytes(serialize_message(msg_convert.state_to_msg(ns, p, w))))
    assert state == msg_convert.state_from_msg(msg_convert.state_to_msg(ns, p, w))
    assert state[0] == ns and max(abs(a - b) for a, b in zip(state[1], p)) < 1e-12
    assert msg_convert.torque_from_bytes(
        bytes(serialize_message(msg_convert.torque_msg(ns, u)))) == (ns, u)
    assert msg_convert.vector_from_bytes(bytes(serialize_message(vector_msg(ns, u)))) == (ns, u)
    msg = msg_convert.command_to_msg(ns, commands, dt_ns)
    msg_convert.command_template(len(commands))          # as the nodes learn theirs
    read = msg_convert.command_from_bytes(bytes(serialize_message(msg)))
    assert read == msg_convert.command_from_msg(msg)
    assert [stamp for stamp, _ in read] == [ns + j * dt_ns for j in range(len(commands))]
    assert [(c.w, c.w_dot) for _, c in read] == [(c.w, c.w_dot) for c in commands]
    assert max(abs(a - b) for (_, c), given in zip(read, commands)
               for a, b in zip(c.p, given.p)) < 1e-12


def test_a_command_of_a_length_not_learned_is_decoded_by_rclpy_and_an_empty_one_refused():
    commands = [Command(p=(0.1 * j, 0.0, 0.0)) for j in range(7)]
    msg = msg_convert.command_to_msg(2 * NS, commands, 10 ** 6)
    data = bytes(serialize_message(msg))
    assert len(data) not in {len(msg_convert.command_template(n).base) for n in (1, 2, 10)}
    assert msg_convert.command_from_bytes(data) == msg_convert.command_from_msg(msg)
    assert [stamp for stamp, _ in msg_convert.command_from_bytes(data)] == [
        2 * NS + j * 10 ** 6 for j in range(7)]
    with pytest.raises(ValueError, match='holds no point') as error:
        msg_convert.command_from_bytes(
            bytes(serialize_message(msg_convert.command_to_msg(NS, [], 1))))
    assert msg_convert.reason(error.value) == 'malformed'


def test_another_layout_is_decoded_by_rclpy_and_a_wrong_frame_refused():
    msg = vector_msg(5 * NS + 7, (1.0, 2.0, 3.0))
    msg.header.frame_id = 'a_much_longer_frame_name'            # another length
    with pytest.raises(ValueError, match="frame_id is 'a_much_longer_frame_name'") as error:
        msg_convert.vector_from_bytes(bytes(serialize_message(msg)))
    assert msg_convert.reason(error.value) == 'wrong frame'
    torque = msg_convert.torque_msg(NS, (1.0, 2.0, 3.0))
    torque.header.frame_id = 'world'
    with pytest.raises(ValueError, match="expected 'body'"):
        msg_convert.torque_from_bytes(bytes(serialize_message(torque)))
    odometry = msg_convert.state_to_msg(NS, (0.1, 0.2, 0.3), (1.0, 2.0, 3.0))
    odometry.pose.covariance[0] = 1.0                           # same length, other bytes
    data = bytes(serialize_message(odometry))
    assert msg_convert.state_template().read(data) is None
    assert msg_convert.state_from_bytes(data) == msg_convert.state_from_msg(odometry)


@pytest.mark.parametrize('bad, match', [
    (msg_convert.state_to_msg(NS, (0, 0, 0), (math.nan, 0, 0)), 'not finite'),
    (msg_convert.state_to_msg(NS, (0, 0, 0), (math.inf, 0, 0)), 'not finite'),
])
def test_bad_values_are_refused_as_from_messages(bad, match):
    with pytest.raises(ValueError, match=match):
        msg_convert.state_from_bytes(bytes(serialize_message(bad)))


@pytest.mark.parametrize('w', [0.0, 0.999, 2.0])
def test_zero_and_non_unit_quaternions_refused(w):
    msg = msg_convert.state_to_msg(NS, (0, 0, 0), (0, 0, 0))
    msg.pose.pose.orientation.w = w
    with pytest.raises(ValueError, match='not a unit quaternion') as error:
        msg_convert.state_from_bytes(bytes(serialize_message(msg)))
    assert msg_convert.reason(error.value) == 'not a rotation'


def test_garbage_bytes_are_a_value_error():
    with pytest.raises(ValueError, match='cannot decode'):
        msg_convert.torque_from_bytes(b'\x00\x01\x00\x00\x01')


def test_template_refuses_what_it_cannot_hold():
    with pytest.raises(ValueError, match='not a number'):
        Template(Vector3Stamped(), ['header.frame_id'])
    template = Template(Vector3Stamped(), ['vector.x', 'header.stamp.sec'])
    data = template.write((2.5, 7))
    back = deserialize_message(data, Vector3Stamped)
    assert (back.vector.x, back.header.stamp.sec) == (2.5, 7)
    assert template.read(data) == (2.5, 7)
    covariance = Template(Imu(), ['angular_velocity_covariance[4]'])
    assert deserialize_message(covariance.write((-3.5,)), Imu).angular_velocity_covariance[
        4] == -3.5


def _parent(msg, path: str):
    """Return (the object holding the field at a path like `a.b[0].c`, the field's name)."""
    *steps, name = path.split('.')
    for step in steps:
        match = re.fullmatch(r'(\w+)(?:\[(\d+)\])?', step)
        msg = getattr(msg, match.group(1))
        if match.group(2) is not None:
            msg = msg[int(match.group(2))]
    return msg, name


def _distinct_values(msg, fields):
    """Set a random value of its type in each field of `msg`; return (values, struct codes)."""
    values, codes = [], []
    for path in fields:
        parent, name = _parent(msg, path)
        kind = type(parent).get_fields_and_field_types()[name]
        if kind in ('double', 'float'):
            value = RANDOM.randrange(-2 ** 20, 2 ** 20) / 1024     # exact in a float32 too
        else:
            bits = int(re.sub(r'\D', '', kind))
            value = RANDOM.randrange(-2 ** (bits - 1), 2 ** (bits - 1)) if kind.startswith(
                'int') else RANDOM.randrange(2 ** bits)
        setattr(parent, name, value)
        values.append(value)
        codes.append('<' + _STRUCT[kind])
    return tuple(values), codes


@pytest.mark.parametrize('name', TEMPLATES)
def test_each_field_sits_where_rclpy_and_rosbags_put_it(name):
    template = TEMPLATES[name]()
    assert template.base == rosbags_bytes(deserialize_message(template.base, template.type))
    msg = deserialize_message(template.base, template.type)
    values, codes = _distinct_values(msg, template.fields)
    # rclpy's bytes on the computed offsets only (elsewhere its padding is whatever it was).
    theirs = bytes(serialize_message(msg))
    for path, offset, code, value in zip(template.fields, template.offsets, codes, values):
        assert struct.unpack_from(code, theirs, offset)[0] == value, path
    assert template.read(theirs) == values
    assert template.write(values) == rosbags_bytes(msg)
    assert deserialize_message(template.write(values), template.type) == msg


@pytest.mark.parametrize('trial', range(5))
def test_the_per_step_bytes_are_rosbags_bytes(trial):
    ns, p, w, u = random_ns(), random_mrp(), random_vec(5), random_vec(80)
    commands, dt_ns = random_commands()
    msg_convert.command_template(len(commands))
    assert msg_convert.state_bytes(ns, p, w) == rosbags_bytes(msg_convert.state_to_msg(ns, p, w))
    assert msg_convert.torque_bytes(ns, u) == rosbags_bytes(msg_convert.torque_msg(ns, u))
    for frame in ('body', 'world'):
        assert msg_convert.vector_bytes(ns, u, frame) == rosbags_bytes(
            vector_msg(ns, u, frame))
    assert msg_convert.command_bytes(ns, commands, dt_ns) == rosbags_bytes(
        msg_convert.command_to_msg(ns, commands, dt_ns))
    assert msg_convert.clock_bytes(ns) == rosbags_bytes(Clock(clock=msg_convert.ns_to_stamp(ns)))
    # The viz node's messages, as its `show` writes them.
    shapes = viz.scene(p, random_mrp(), u, R_CM)
    stamp = (ns // NS, ns % NS)
    markers = MarkerArray(markers=[viz.marker(i, shape, msg_convert.ns_to_stamp(ns))
                                   for i, shape in enumerate(shapes)])
    assert viz.scene_template(R_CM).write(tuple(
        v for shape in shapes for v in stamp + viz._numbers(shape))) == rosbags_bytes(markers)
    body = viz.body_template()
    expected = deserialize_message(body.base, body.type)
    expected.header.stamp = msg_convert.ns_to_stamp(ns)
    q = expected.transform.rotation
    q.w, q.x, q.y, q.z = mrp_to_quat(p)
    assert body.write(stamp + mrp_to_quat(p)) == rosbags_bytes(expected)


def _marker():
    marker = Marker(ns='ünï', id=-3, type=Marker.TRIANGLE_LIST, frame_locked=True,
                    text='seven', mesh_resource='', mesh_use_embedded_materials=True)
    marker.header.frame_id = 'a'
    marker.color.r = 0.1
    marker.points = [viz._point((1, 2, 3))]
    marker.texture = CompressedImage(format='png', data=[1, 2, 3, 250, 5])
    marker.uv_coordinates = [UVCoordinate(u=0.5, v=0.25)] * 3
    marker.mesh_file = MeshFile(filename='m.dae', data=[7] * 9)
    return marker


@pytest.mark.parametrize('msg', [
    JointState(),                                               # empty float64 sequences
    JointState(name=['a', 'bc'], position=[1.0], velocity=[], effort=[2.0, 3.0]),
    Imu(orientation_covariance=[float(i) for i in range(9)]),   # fixed float64 arrays
    Float32MultiArray(data=[0.5, -1.0, 3.0]),
    Float32MultiArray(layout=MultiArrayLayout(
        dim=[MultiArrayDimension(label='x', size=3, stride=3)], data_offset=1)),
    ByteMultiArray(data=[b'\x01', b'\xff', b'\x00']),          # octets
    MarkerArray(markers=[_marker(), Marker(), _marker()]),      # strings, bools, float32
    MultiDOFJointTrajectory(joint_names=['x', 'yz', ''], points=[
        MultiDOFJointTrajectoryPoint(), MultiDOFJointTrajectoryPoint(
            transforms=[msg_convert.Transform()] * 2)]),
], ids=lambda msg: type(msg).__name__)
def test_the_layout_is_rosbags_bytes_for_assorted_messages(msg):
    template = Template(msg, [])
    assert template.base == rosbags_bytes(msg)
    # rclpy's bytes are the same but for padding, and for the slack its size estimate may
    # leave at the end (a JointState's empty float64 sequences: 8 bytes).
    theirs = bytes(serialize_message(msg))
    assert len(theirs) >= len(template.base)
    assert template.read(theirs[:len(template.base)]) == ()


def test_the_same_prototype_always_gives_the_same_bytes():
    for build in (msg_convert.state_template.__wrapped__,
                  lambda: msg_convert.command_template.__wrapped__(10)):
        bases = {build().base for _ in range(1000)}
        assert len(bases) == 1


def test_importing_convert_builds_no_template():
    code = ('from pendulum3d_ros.ros import msg_convert as c\n'
            'print(sum(f.cache_info().currsize for f in (c.state_template, c.torque_template, '
            'c.vector_template, c.clock_template, c.command_template)), '
            'len(c._COMMAND_BY_LENGTH))\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.split() == ['0', '0']


def test_a_layout_rclpy_reads_otherwise_is_refused(monkeypatch):
    monkeypatch.setitem(cdr_templates._CODES, 'int32', 'q')          # a stamp's sec 8 bytes long
    with pytest.raises(ValueError, match='not the one rclpy reads'):
        Template(vector_msg(NS, (1.0, 2.0, 3.0)), [])


def test_big_endian_bytes_are_left_to_rclpy():
    msg = msg_convert.state_to_msg(3 * NS + 5, (0.1, 0.2, 0.3), (1.0, 2.0, 3.0))
    data = bytes(STORE.serialize_cdr(_rosbags_message(msg), 'nav_msgs/msg/Odometry',
                                     little_endian=False))
    assert msg_convert.state_template().read(data) is None
    assert msg_convert.state_from_bytes(data) == msg_convert.state_from_msg(msg)
