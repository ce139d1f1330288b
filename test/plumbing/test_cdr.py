"""`pendulum3d_ros.plumbing.cdr` against what rclpy serializes and how rclpy splits a time."""

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Vector3Stamped
from pendulum3d_ros.plumbing import cdr
import pytest
from rclpy.serialization import serialize_message
from rclpy.time import Time
from std_msgs.msg import String


@pytest.mark.parametrize('ns', [0, 1, 999_999_999, 1_000_000_000, 1_700_000_000_123_456_789])
def test_split_ns_is_rclpys_and_stamp_ns_its_inverse(ns):
    sec, nanosec = cdr.split_ns(ns)
    assert (sec, nanosec) == Time(nanoseconds=ns).seconds_nanoseconds()
    assert cdr.stamp_ns(sec, nanosec) == ns


@pytest.mark.parametrize('text', ['', 'body', 'world', 'ü' * 3])
def test_string_bytes_are_rclpys(text):
    data = serialize_message(String(data=text))
    assert data[:cdr.HEADER_SIZE] == cdr.HEADER
    expected = cdr.string_bytes(text)
    assert data[cdr.HEADER_SIZE:cdr.HEADER_SIZE + len(expected)] == expected


def test_leading_stamp_of_a_time():
    data = serialize_message(TimeMsg(sec=12, nanosec=34))
    assert cdr.leading_stamp(data) == (12, 34)
    with pytest.raises(ValueError, match='5 bytes holds no stamp'):
        cdr.leading_stamp(data[:5])


@pytest.mark.parametrize('frame_id', ['', 'abc', 'abcdefg'])
def test_stamped_vector3_and_what_it_leaves_to_a_decoder(frame_id):
    msg = Vector3Stamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 5
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = 1.0, -2.0, 0.5
    data = serialize_message(msg)
    assert cdr.stamped_vector3(data, 0) == (3_000_000_005, (1.0, -2.0, 0.5))
    end = data.index(frame_id.encode() + b'\x00') + len(frame_id) + 1
    end += cdr.padding(end, 8) + 24
    assert cdr.stamped_vector3(data[:end - 1], 0) is None              # cut off
    assert cdr.stamped_vector3(data, 1) is None                        # past the end
    assert cdr.stamped_vector3(b'\x00\x07' + data[2:], 0) is None      # XCDR2
