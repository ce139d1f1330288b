"""
Classic CDR (XCDR1), as Fast DDS writes it for ROS 2 Jazzy, and stamps as integer ns.

The one statement of the wire rules the package reads and writes bytes by: the node's
templates (`pendulum3d_ros.ros.cdr_templates`), the bag floor's stamp peek (`bag.schema`) and the
figures' vector peek (`analysis.recording`). A message is a 4-byte encapsulation header (its
second byte: 1 little endian, 0 big endian) then its fields, each primitive aligned to its own
size counted from the header's end; a string is a uint32 length counting its NUL, its UTF-8
bytes and the NUL. A message with a Header begins with its stamp (int32 sec, uint32 nanosec),
then the frame_id string.
"""

from __future__ import annotations

import struct
from typing import Tuple

#: CDR_LE, no options: the encapsulation header rclpy writes on a little-endian host.
HEADER = b'\x00\x01\x00\x00'
HEADER_SIZE = len(HEADER)
NS_PER_S = 1_000_000_000

#: A little-endian uint32 count: a string's length, a sequence's number of elements.
COUNT = struct.Struct('<I')
_STAMP_AND_LENGTH = {'<': struct.Struct('<iII'), '>': struct.Struct('>iII')}
_STAMP = {'<': struct.Struct('<iI'), '>': struct.Struct('>iI')}
_VECTOR3 = {'<': struct.Struct('<3d'), '>': struct.Struct('>3d')}


def stamp_ns(sec: int, nanosec: int) -> int:
    """Return a builtin_interfaces/Time (sec, nanosec) as integer ns."""
    return sec * NS_PER_S + nanosec


def split_ns(ns: int) -> Tuple[int, int]:
    """Return integer ns as a builtin_interfaces/Time's (sec, nanosec), nanosec in [0, 1 s)."""
    return divmod(ns, NS_PER_S)


def padding(offset: int, size: int) -> int:
    """Return how many zero bytes align ``offset`` (from the header's start) to ``size``."""
    return -(offset - HEADER_SIZE) % size


def string_bytes(text: str) -> bytes:
    """Return a string as little-endian CDR writes it: length with the NUL, bytes, NUL."""
    encoded = text.encode('utf-8') + b'\x00'
    return COUNT.pack(len(encoded)) + encoded


def leading_stamp(data: bytes) -> Tuple[int, int]:
    """
    Return (sec, nanosec) of the stamp a CDR message begins with (a Header's, a Clock's).

    The byte order is the header's second byte's lowest bit, as the encapsulations of XCDR1
    and XCDR2 have it. ValueError for fewer than 12 bytes.
    """
    if len(data) < HEADER_SIZE + 8:
        raise ValueError(f'a message of {len(data)} bytes holds no stamp (12 bytes at least)')
    return _STAMP['<' if data[1] & 1 else '>'].unpack_from(data, HEADER_SIZE)


def stamped_vector3(data: bytes, skip: int):
    """
    Return (stamp ns, (x, y, z)) of a message that is a Header then float64s.

    x, y, z are the three float64 ``skip`` float64s after the Header (its stamp, frame_id
    and the padding to 8): 0 for a Vector3Stamped's vector, 3 for a WrenchStamped's torque.
    None for bytes of another encapsulation or too short for the layout, for the caller to
    decode another way.
    """
    # Plain CDR only (encapsulation 0 or 1): its second byte is the byte order.
    if len(data) < HEADER_SIZE + 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    order = '<' if data[1] else '>'
    sec, nanosec, length = _STAMP_AND_LENGTH[order].unpack_from(data, HEADER_SIZE)
    start = HEADER_SIZE + 12 + length
    start += padding(start, 8) + 8 * skip
    if start + 24 > len(data):
        return None
    return sec * NS_PER_S + nanosec, _VECTOR3[order].unpack_from(data, start)
