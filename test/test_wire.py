"""
The per-step topics' bytes against rclpy's own serializer, both ways, on random values.

`Template` learns its layout from rclpy; these tests check that what it writes rclpy reads as
the same message object, and that what it reads from rclpy's bytes is what was set, or that
it declines bytes of another layout (which then go to rclpy).
"""

import math
import random

from geometry_msgs.msg import Vector3Stamped
from pendulum3d_ros.core.error_dynamics import Command
from pendulum3d_ros.ros import convert
from pendulum3d_ros.ros.wire import Template
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

RANDOM = random.Random(20261214)
NS = 1_000_000_000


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
        (convert.state_bytes(ns, p, w), convert.state_to_msg(ns, p, w)),
        (convert.torque_bytes(ns, u), convert.torque_msg(ns, u)),
        (convert.vector_bytes(ns, u), convert.vector_msg(ns, u)),
        (convert.vector_bytes(ns, p, 'world'), convert.vector_msg(ns, p, 'world')),
        (convert.command_bytes(ns, commands, dt_ns),
         convert.command_to_msg(ns, commands, dt_ns)),
        (convert.clock_bytes(ns), Clock(clock=convert.ns_to_stamp(ns))),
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
    state = convert.state_from_bytes(bytes(serialize_message(convert.state_to_msg(ns, p, w))))
    assert state == convert.state_from_msg(convert.state_to_msg(ns, p, w))
    assert state[0] == ns and max(abs(a - b) for a, b in zip(state[1], p)) < 1e-12
    assert convert.torque_from_bytes(bytes(serialize_message(convert.torque_msg(ns, u)))) == (
        ns, u)
    assert convert.vector_from_bytes(bytes(serialize_message(convert.vector_msg(ns, u)))) == (
        ns, u)
    msg = convert.command_to_msg(ns, commands, dt_ns)
    convert.command_template(len(commands))          # as the nodes learn theirs
    read = convert.command_from_bytes(bytes(serialize_message(msg)))
    assert read == convert.command_from_msg(msg)
    assert [stamp for stamp, _ in read] == [ns + j * dt_ns for j in range(len(commands))]
    assert [(c.w, c.w_dot) for _, c in read] == [(c.w, c.w_dot) for c in commands]
    assert max(abs(a - b) for (_, c), given in zip(read, commands)
               for a, b in zip(c.p, given.p)) < 1e-12


def test_a_command_of_a_length_not_learned_is_decoded_by_rclpy_and_an_empty_one_refused():
    commands = [Command(p=(0.1 * j, 0.0, 0.0)) for j in range(7)]
    msg = convert.command_to_msg(2 * NS, commands, 10 ** 6)
    data = bytes(serialize_message(msg))
    assert len(data) not in {len(convert.command_template(n).base) for n in (1, 2, 10)}
    assert convert.command_from_bytes(data) == convert.command_from_msg(msg)
    assert [stamp for stamp, _ in convert.command_from_bytes(data)] == [
        2 * NS + j * 10 ** 6 for j in range(7)]
    with pytest.raises(ValueError, match='holds no point') as error:
        convert.command_from_bytes(bytes(serialize_message(convert.command_to_msg(NS, [], 1))))
    assert convert.reason(error.value) == 'malformed'


def test_another_layout_is_decoded_by_rclpy_and_a_wrong_frame_refused():
    msg = convert.vector_msg(5 * NS + 7, (1.0, 2.0, 3.0))
    msg.header.frame_id = 'a_much_longer_frame_name'            # another length
    with pytest.raises(ValueError, match="frame_id is 'a_much_longer_frame_name'") as error:
        convert.vector_from_bytes(bytes(serialize_message(msg)))
    assert convert.reason(error.value) == 'wrong frame'
    torque = convert.torque_msg(NS, (1.0, 2.0, 3.0))
    torque.header.frame_id = 'world'
    with pytest.raises(ValueError, match="expected 'body'"):
        convert.torque_from_bytes(bytes(serialize_message(torque)))
    odometry = convert.state_to_msg(NS, (0.1, 0.2, 0.3), (1.0, 2.0, 3.0))
    odometry.pose.covariance[0] = 1.0                           # same length, other bytes
    data = bytes(serialize_message(odometry))
    assert convert.state_template().read(data) is None
    assert convert.state_from_bytes(data) == convert.state_from_msg(odometry)


@pytest.mark.parametrize('bad, match', [
    (convert.state_to_msg(NS, (0, 0, 0), (math.nan, 0, 0)), 'not finite'),
    (convert.state_to_msg(NS, (0, 0, 0), (math.inf, 0, 0)), 'not finite'),
])
def test_bad_values_are_refused_as_from_messages(bad, match):
    with pytest.raises(ValueError, match=match):
        convert.state_from_bytes(bytes(serialize_message(bad)))


@pytest.mark.parametrize('w', [0.0, 0.999, 2.0])
def test_zero_and_non_unit_quaternions_refused(w):
    msg = convert.state_to_msg(NS, (0, 0, 0), (0, 0, 0))
    msg.pose.pose.orientation.w = w
    with pytest.raises(ValueError, match='not a unit quaternion') as error:
        convert.state_from_bytes(bytes(serialize_message(msg)))
    assert convert.reason(error.value) == 'not a rotation'


def test_garbage_bytes_are_a_value_error():
    with pytest.raises(ValueError, match='cannot decode'):
        convert.torque_from_bytes(b'\x00\x01\x00\x00\x01')


def test_template_refuses_what_it_cannot_hold():
    with pytest.raises(ValueError, match='not a number'):
        Template(Vector3Stamped(), ['header.frame_id'])
    template = Template(Vector3Stamped(), ['vector.x', 'header.stamp.sec'])
    data = template.write((2.5, 7))
    back = deserialize_message(data, Vector3Stamped)
    assert (back.vector.x, back.header.stamp.sec) == (2.5, 7)
    assert template.read(data) == (2.5, 7)
