"""
Serialized messages of the per-step topics, written and read without message objects.

rclpy spends most of a node's time turning Python message objects into C structures and back
(`Publisher.publish`, the subscription's take). The nodes skip that: they publish bytes
(`Publisher.publish(bytes)`) and subscribe with ``raw=True``. The bytes come from a
`Template`: in CDR a message whose strings and sequence lengths are fixed has its numbers at
fixed offsets, so once the bytes of one message are known the next differs only in its
numbers. The template computes those bytes and offsets from the message definition (the
class's field names and `SLOT_TYPES`), with the rules of classic CDR (XCDR1, what Fast DDS
writes for ROS 2 Jazzy; `pendulum3d_ros.plumbing.cdr`): a 4-byte encapsulation header (little
endian), then each primitive aligned to its own size counted from the header's end; a string
as a uint32 length counting its NUL, its UTF-8 bytes and the NUL; a sequence as a uint32 count
then its elements; a fixed array as its elements alone; a nested message inline. Padding is
zero, so a prototype always gives the same bytes. A message is written by packing numbers into
a copy of them and read by unpacking, once the bytes other than numbers and padding (which
rclpy leaves uninitialised) match. Bytes of another layout (another frame id, byte order or
length) are left to rclpy (`Template.read` returns None for them). Each template checks as it
is built that rclpy reads its bytes as the prototype; the tests compare them with rosbags'
serializer byte for byte.
"""

import functools
import struct
from typing import Dict, List, Optional, Sequence, Tuple

from pendulum3d_ros.plumbing import cdr
from rclpy.serialization import deserialize_message, serialize_message
from rosidl_parser.definition import AbstractNestedType, AbstractSequence, AbstractString
from rosidl_parser.definition import Array, BasicType, NamespacedType

# rosidl basic types a template may replace -> struct codes; then those it only lays out.
_NUMBERS = {'double': 'd', 'float': 'f', 'int8': 'b', 'uint8': 'B', 'int16': 'h',
            'uint16': 'H', 'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q'}
_CODES = {**_NUMBERS, 'boolean': '?', 'octet': 'B'}


@functools.lru_cache(maxsize=None)
def _members(cls) -> Tuple:
    """Return ((field name, rosidl type), ...) of a message class, in wire order."""
    names = tuple(cls.get_fields_and_field_types())
    if len(names) != len(cls.SLOT_TYPES):
        raise ValueError(f'{cls.__name__}: field names and SLOT_TYPES disagree')
    return tuple(zip(names, cls.SLOT_TYPES))


class _Layout:
    """The CDR bytes of a message (zero padding), where its primitives sit, its padding."""

    def __init__(self, msg):
        self.data = bytearray(cdr.HEADER)
        self.primitives: Dict[str, Tuple[int, str]] = {}    # path -> (offset, rosidl type)
        self.padding: List[Tuple[int, int]] = []
        self._message(msg, '')

    def _align(self, size: int) -> None:
        pad = cdr.padding(len(self.data), size)
        if pad:
            self.padding.append((len(self.data), len(self.data) + pad))
            self.data += bytes(pad)

    def _message(self, msg, prefix: str) -> None:
        for name, kind in _members(type(msg)):
            self._value(getattr(msg, name), kind, prefix + name)

    def _value(self, value, kind, path: str) -> None:
        if isinstance(kind, BasicType):
            self._primitives(kind.typename, [value], [path])
        elif isinstance(kind, AbstractString):         # not a wide string
            self._align(4)
            self.data += cdr.string_bytes(value)
        elif isinstance(kind, NamespacedType):
            self._message(value, path + '.')
        elif isinstance(kind, AbstractNestedType):
            if isinstance(kind, AbstractSequence):
                self._align(4)
                self.data += cdr.COUNT.pack(len(value))
            elif isinstance(kind, Array) and len(value) != kind.size:
                raise ValueError(f'{path} holds {len(value)} elements, not {kind.size}')
            inner = kind.value_type
            if isinstance(inner, BasicType):
                self._primitives(inner.typename, value,
                                 [f'{path}[{i}]' for i in range(len(value))])
            else:
                for i, item in enumerate(value):
                    self._value(item, inner, f'{path}[{i}]')
        else:       # wide strings, char, long double: none on the topics here
            raise ValueError(f'{path}: no CDR layout here for {type(kind).__name__}')

    def _primitives(self, typename: str, values, paths: List[str]) -> None:
        """Append primitives of one type, aligned to their size: an empty run not at all."""
        if typename not in _CODES:
            raise ValueError(f'{paths[0] if paths else typename}: no CDR layout here for '
                             f'{typename}')
        if not paths:
            return
        code = _CODES[typename]
        size = struct.calcsize(code)
        self._align(size)
        if typename == 'octet':          # rclpy holds an octet as a 1-byte bytes object
            values = [v[0] if isinstance(v, bytes) else v for v in values]
        start = len(self.data)
        self.data += struct.pack(f'<{len(paths)}{code}', *values)
        for i, path in enumerate(paths):
            self.primitives[path] = (start + i * size, typename)


class Template:
    """
    The CDR bytes of `prototype` with the numbers at `fields` replaceable.

    A field is a number's path as Python reaches it, with indices into sequences and arrays
    (``points[0].time_from_start.sec``, ``pose.covariance[3]``); `offsets` are where the
    fields sit in `base`. ValueError if a field is not a number of the prototype, or if rclpy
    does not read `base` as the prototype.
    """

    def __init__(self, prototype, fields: Sequence[str]):
        self.type = type(prototype)
        self.fields = tuple(fields)
        layout = _Layout(prototype)
        self.base = bytes(layout.data)
        self._slots = []                     # (offset, struct) per field
        for path in self.fields:
            offset, typename = layout.primitives.get(path, (None, None))
            if typename not in _NUMBERS:
                raise ValueError(f'{path} is not a number a template can hold in a '
                                 f'{self.type.__name__} (a {typename or "non-primitive"})')
            self._slots.append((offset, struct.Struct('<' + _NUMBERS[typename])))
        self.offsets = tuple(offset for offset, _ in self._slots)
        self._fixed = self._fixed_ranges(layout.padding)
        self._check(prototype)

    def _check(self, prototype) -> None:
        # Against what rclpy makes of the prototype, not the prototype itself: a float32
        # field holds a Python float until rclpy rounds it. Not against the length of
        # rclpy's bytes: `serialize_message` returns the size it estimated, which can end in
        # slack (8 bytes more for a JointState with empty float64 sequences).
        expected = deserialize_message(serialize_message(prototype), self.type)
        try:
            same = deserialize_message(self.base, self.type) == expected
        except Exception:                # rclpy raises bare errors for bytes it refuses
            same = False
        if not same:
            raise ValueError(f'the CDR layout computed for a {self.type.__name__} '
                             f'({len(self.base)} bytes) is not the one rclpy reads')

    def _fixed_ranges(self, padding: List[Tuple[int, int]]):
        """Return the byte ranges no field or padding covers: `read` needs them to match."""
        covered = sorted([(offset, offset + s.size) for offset, s in self._slots] + padding)
        ranges, position = [], 0
        for start, end in covered:
            if start > position:
                ranges.append((position, start))
            position = max(position, end)
        if position < len(self.base):
            ranges.append((position, len(self.base)))
        return tuple(ranges)

    def write(self, values: Sequence) -> bytes:
        """Return the serialized message with `values` at the template's fields, in order."""
        data = bytearray(self.base)
        for (offset, packer), value in zip(self._slots, values):
            packer.pack_into(data, offset, value)
        return bytes(data)

    def read(self, data: bytes) -> Optional[Tuple]:
        """Return the values at the template's fields, or None if `data` has another layout."""
        if len(data) != len(self.base):
            return None
        base = self.base
        for start, end in self._fixed:
            if data[start:end] != base[start:end]:
                return None
        return tuple(packer.unpack_from(data, offset)[0] for offset, packer in self._slots)
