"""
Serialized messages of the per-step topics, written and read without message objects.

rclpy spends most of a node's time turning Python message objects into C structures and back
(`Publisher.publish`, the subscription's take). The nodes skip that: they publish bytes
(`Publisher.publish(bytes)`) and subscribe with ``raw=True``. The bytes come from a
`Template`: CDR lays out a message whose strings and sequence lengths are fixed at fixed
offsets, so once the bytes of one message are known the next differs only in its numbers.
The template learns where each number sits from rclpy's own serializer (it serializes a
prototype, then the prototype with one field changed, and takes the bytes that differ), then
writes a message by packing numbers into a copy of the prototype's bytes and reads one by
unpacking them. Alignment padding (found as the bytes rclpy's deserializer ignores) is zeroed
and not compared. Bytes that do not fit the template (another frame id, byte order or
length) are decoded by rclpy instead (`Template.read` returns None for them). CDR itself is
rclpy's: the tests check both directions against `serialize_message`/`deserialize_message`.
"""

import contextlib
import os
import re
import struct
import sys
from typing import Optional, Sequence, Tuple

from rclpy.serialization import deserialize_message, serialize_message

# rosidl field types of the numbers a template may hold -> struct codes.
_CODES = {'double': 'd', 'float': 'f', 'int32': 'i', 'uint32': 'I', 'int64': 'q',
          'uint64': 'Q', 'int16': 'h', 'uint16': 'H', 'int8': 'b', 'uint8': 'B'}
_STEP = re.compile(r'^([a-z_][a-z0-9_]*)(?:\[(\d+)\])?$')


def _parent_and_name(msg, path: str):
    """Return (object holding the field, field name) of a dotted path like `a.b[0].c`."""
    node = msg
    steps = path.split('.')
    for step in steps[:-1]:
        match = _STEP.match(step)
        if match is None:
            raise ValueError(f'bad field path {path!r}')
        node = getattr(node, match.group(1))
        if match.group(2) is not None:
            node = node[int(match.group(2))]
    return node, steps[-1]


def _code(msg, path: str) -> str:
    parent, name = _parent_and_name(msg, path)
    kind = type(parent).get_fields_and_field_types().get(name)
    if kind not in _CODES:
        raise ValueError(f'{path} is a {kind}, not a number a template can hold')
    return _CODES[kind]


def _probe(code: str, index: int):
    """Return a value of `code` with no zero byte, distinct per field."""
    if code in 'df':
        return -1.2345678901234567e-3 * (index + 1) - 7.0
    size = struct.calcsize(code)
    value = int.from_bytes(bytes([0x5A ^ (index & 0x0F)] * size), 'little')
    return value - (1 << (8 * size - 1)) if code.islower() and value >= 1 << (8 * size - 1) \
        else value


@contextlib.contextmanager
def _quiet():
    """Silence file descriptors 1 and 2: rclpy's C deserializer prints what it refuses."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    with open(os.devnull, 'w') as null:
        os.dup2(null.fileno(), 1)
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)


class Template:
    """
    The CDR bytes of `prototype` with the numbers at `fields` (dotted paths) replaceable.

    `find_padding` False skips the padding search (one decode per byte: 2.8 s for the viz
    node's 2.8 kB MarkerArray): the padding keeps the bytes rclpy left there, so `read`
    matches only bytes this template wrote (others are decoded by rclpy instead).
    """

    def __init__(self, prototype, fields: Sequence[str], find_padding: bool = True):
        self.type = type(prototype)
        self.fields = tuple(fields)
        self.base = bytes(serialize_message(prototype))
        if self.base[:2] not in (b'\x00\x01', b'\x00\x00'):
            raise ValueError(f'unexpected CDR encapsulation {self.base[:4]!r}')
        self._order = '<' if self.base[1] == 1 else '>'
        self._slots = []                     # (offset, struct) per field
        for index, path in enumerate(self.fields):
            code = _code(prototype, path)
            self._slots.append((self._locate(prototype, path, code, index),
                                struct.Struct(self._order + code)))
        # rclpy leaves alignment padding as it finds it in memory: zero it, and let `read`
        # ignore it, so that the same message always has the same bytes.
        padding = self._padding(prototype) if find_padding else set()
        self.base = bytes(0 if i in padding else b for i, b in enumerate(self.base))
        self._fixed = self._fixed_ranges(padding)

    def _locate(self, prototype, path: str, code: str, index: int) -> int:
        parent, name = _parent_and_name(prototype, path)
        original = getattr(parent, name)
        probe = _probe(code, index)
        setattr(parent, name, probe)
        try:
            changed = bytes(serialize_message(prototype))
        finally:
            setattr(parent, name, original)
        if len(changed) != len(self.base):
            raise ValueError(f'{path}: changing it changes the message length')
        # CDR aligns a number to its size, counted from the end of the 4-byte encapsulation.
        packed = struct.pack(self._order + code, probe)
        found = [p for p in range(4, len(changed) - len(packed) + 1, len(packed))
                 if changed[p:p + len(packed)] == packed and self.base[p:p + len(packed)]
                 != packed]
        if len(found) != 1:
            raise ValueError(f'{path}: cannot locate it in the serialized message')
        return found[0]

    def _padding(self, prototype) -> set:
        """Return the offsets of padding: bytes whose value the message does not depend on."""
        padding = set()
        data = bytearray(self.base)
        with _quiet():
            for i in range(4, len(data)):
                data[i] ^= 0xFF
                try:
                    if deserialize_message(bytes(data), self.type) == prototype:
                        padding.add(i)
                except Exception:        # rclpy raises bare errors for broken bytes
                    pass
                data[i] ^= 0xFF
        return padding

    def _fixed_ranges(self, padding: set):
        """Return the byte ranges no field or padding covers: `read` needs them to match."""
        covered = sorted([(offset, offset + s.size) for offset, s in self._slots]
                         + [(i, i + 1) for i in padding])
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
