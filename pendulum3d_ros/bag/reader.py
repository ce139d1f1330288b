"""
Reading a bag's messages: every file of a split bag, as one bag, in log time order.

A bag is the folder rosbag2 writes: ``metadata.yaml`` and the MCAP files it lists (one, or
several as ``ros2 bag record --max-bag-size`` leaves them); a folder without a readable
metadata.yaml is read as its ``.mcap`` files in the order of their ``_N`` number; a single
``.mcap`` file is a bag too.

The MCAP records are read by the ``mcap`` library: the summary, chunk indexes, message indexes
and metadata of a finished file by its `SeekingReader` and record classes; a file without a
summary (a recording killed hard) by its `StreamReader`, which stops at the first record that
is cut off (EndOfFile) or damaged (a CRC, a decompression error): everything before it is
kept. Hand-written here: the loop over the message records inside a decompressed chunk
(`_chunk_records`), an order of magnitude faster than ``mcap.stream_reader.breakup_chunk`` and
checked against it by the tests; and the log-time merge of the chunks (`_ordered`), since
mcap's own ordering queue is several times slower than rosbags' reader (benchmarks/speed/bags.py).

Memory: a chunk's messages at a time, plus those of chunks whose log times overlap it; across
files the same, by a merge that only holds one message per file.
"""

import bisect
from dataclasses import dataclass
from dataclasses import field as dataclass_field
import heapq
import io
from operator import attrgetter
from pathlib import Path
import re
import struct
from typing import NamedTuple
import zlib

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel
from mcap.records import Chunk
from mcap.records import Header
from mcap.records import Message
from mcap.records import MessageIndex
from mcap.records import Metadata
from mcap.records import Schema
from mcap.stream_reader import StreamReader
from pendulum3d_ros.core.exceptions import BagError
import yaml
import zstandard

_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_RECORD_SIZE = 1 + 8 + 20
# Errors that mean "the bytes from here on are not a complete, valid MCAP record".
_DAMAGE = (McapError, struct.error, ValueError, zstandard.ZstdError, EOFError)
_RECORD = struct.Struct('<BQ')
_MESSAGE = struct.Struct('<HIQQ')
_MESSAGE_FIXED = _MESSAGE.size       # channel id, sequence, log time, publish time
_NUMBERED = re.compile(r'_(\d+)\.mcap$')


class BagSchema(NamedTuple):
    """The schema a file stores for a message type: name, encoding (``ros2msg``), text."""

    name: str
    encoding: str
    text: str


class BagMessage(NamedTuple):
    """One recorded message, still serialized, with the schema its file stores for it."""

    topic: str
    type_name: str
    log_time: int
    publish_time: int
    data: bytes
    schema: BagSchema = None


class _Raw(NamedTuple):
    """A message record as read from a chunk, before its channel is looked up."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


# --------------------------------------------------------------------------------------------
# The files of a bag


def bag_files(bag) -> list:
    """
    Return the MCAP files of a bag, in the order of the bag.

    A ``.mcap`` file is a bag of itself. For a folder: the files metadata.yaml lists
    (``relative_file_paths``), else, with no readable metadata.yaml, its ``.mcap`` files in the
    order of their ``_N`` number.

    :raises BagError: when there is no bag at ``bag``, it holds no file, or a file that
        metadata.yaml lists is missing.
    """
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    if not bag.is_dir():
        raise BagError(f'no bag at {bag}')
    listed = _listed_files(bag)
    if listed:
        missing = [name for name in listed if not (bag / name).is_file()]
        if missing:
            raise BagError(f'bag {bag}: metadata.yaml lists {", ".join(missing)}, which '
                           f'{"is" if len(missing) == 1 else "are"} not there')
        return [bag / name for name in listed]
    candidates = sorted(bag.glob('*.mcap'), key=_file_order)
    if not candidates:
        raise BagError(f'bag {bag} holds no .mcap file')
    return candidates


def _listed_files(bag_dir: Path) -> list:
    try:
        info = yaml.safe_load((bag_dir / 'metadata.yaml').read_text(encoding='utf-8'))
        paths = info['rosbag2_bagfile_information']['relative_file_paths']
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return []
    if not isinstance(paths, list):
        return []
    return [str(p) for p in paths if p]


def _file_order(path: Path):
    match = _NUMBERED.search(path.name)
    return (0, int(match.group(1)), path.name) if match else (1, 0, path.name)


def bag_folder(bag) -> Path:
    """Return the folder of a bag given as its folder or as one of its files."""
    bag = Path(bag)
    return bag.parent if bag.is_file() else bag


def find_mcap(bag) -> Path:
    """
    Return the MCAP file of a bag that has one (the file itself when given one).

    :raises BagError: when the bag is split into several files (see `bag_files`).
    """
    files = bag_files(bag)
    if len(files) > 1:
        raise BagError(f'bag {bag} is split into {len(files)} files '
                       f'({", ".join(f.name for f in files)}); read it with bag_files')
    return files[0]


# --------------------------------------------------------------------------------------------
# One file


def _chunk_records(chunk: Chunk, offset: int, validate_crc: bool = True, wanted=None):
    """
    Return (messages, schemas, channels) of a chunk: messages as (log time, order, _Raw).

    ``order`` is the file offset of the chunk times 2**32 plus the record's position in it,
    mcap's tie-break for equal log times. Only messages of the channel ids in ``wanted`` are
    kept (default all). Hand-written, for speed: mcap's breakup_chunk builds an object per
    record (doc/recording.md, reading speed).
    """
    if chunk.compression == 'zstd':
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == '':
        data = chunk.data
    else:
        # lz4 and whatever else mcap knows: let mcap decompress it.
        from mcap.stream_reader import get_chunk_data_stream
        stream, length = get_chunk_data_stream(chunk, validate_crc=False)
        data = stream.read(length) if length else b''
    if len(data) != chunk.uncompressed_size:
        raise BagError(f'the chunk at byte {offset} holds {len(data)} bytes, '
                       f'{chunk.uncompressed_size} announced')
    if validate_crc and chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise BagError(f'the chunk at byte {offset} fails its CRC')
    messages, schemas, channels = [], [], []
    position, end = 0, len(data)
    base = offset << 32
    record = _RECORD.unpack_from
    message = _MESSAGE.unpack_from
    number = 0
    while position < end:
        opcode, length = record(data, position)
        body = position + 9
        position = body + length
        if position > end:
            raise BagError(f'the chunk at byte {offset} has a record running past its end')
        if opcode == Opcode.MESSAGE:
            if length < _MESSAGE_FIXED:
                raise BagError(f'the chunk at byte {offset} has a message record of {length} '
                               'bytes')
            channel_id, sequence, log_time, publish_time = message(data, body)
            number += 1
            if wanted is not None and channel_id not in wanted:
                continue
            messages.append((log_time, base + number, _Raw(
                channel_id, sequence, log_time, publish_time,
                data[body + _MESSAGE_FIXED:position])))
        elif opcode == Opcode.SCHEMA:
            schemas.append(Schema.read(ReadDataStream(io.BytesIO(data[body:position]))))
        elif opcode == Opcode.CHANNEL:
            channels.append(Channel.read(ReadDataStream(io.BytesIO(data[body:position]))))
    return messages, schemas, channels


def _ordered(batches):
    """
    Merge batches of (log time, order, item), each with its smallest log time, in log time.

    A batch (one chunk, or one message outside chunks) is given as (its smallest log time,
    its items); a held item is given out once no later batch can come before it, i.e. once a
    batch starting after it arrives. With chunks in log time order (as recorders write them)
    only the overlap of two chunks is held.
    """
    held = []
    for start, items in batches:
        if held and held[0][0] < start:
            cut = bisect.bisect_left(held, (start,))
            for entry in held[:cut]:
                yield entry[2]
            del held[:cut]
        items.sort()
        if held:
            held = held + items
            held.sort()          # two sorted runs: a linear merge
        else:
            held = items
    for entry in held:
        yield entry[2]


@dataclass
class McapFile:
    """
    One MCAP file of a bag: what its summary (or, without one, its records) tells.

    `read` fills the fields; `messages` yields its messages in log time order.
    """

    path: Path
    size: int = 0
    #: True when the file has a summary with statistics (a finished file)
    complete: bool = False
    header: object = None
    schemas: dict = dataclass_field(default_factory=dict)
    channels: dict = dataclass_field(default_factory=dict)
    #: mcap Summary of a finished file, else None
    summary: object = None
    #: chunk compressions ('' for none), from the chunk indexes or the chunks read so far
    compressions: set = dataclass_field(default_factory=set)
    #: why a file without summary stops where it does
    stopped: str = ''

    @classmethod
    def read(cls, path) -> 'McapFile':
        """Read a file's summary (or note that it has none)."""
        path = Path(path)
        try:
            size = path.stat().st_size
        except OSError as error:
            raise BagError(f'cannot read {path}: {error}') from None
        with open(path, 'rb') as stream:
            if stream.read(len(_MAGIC)) != _MAGIC:
                raise BagError(f'{path} is not an MCAP file (bad magic)')
            found = cls(path, size)
            stream.seek(0)
            reader = SeekingReader(stream, validate_crcs=True)
            try:
                found.header = reader.get_header()
            except _DAMAGE:
                pass                # a file cut off inside its header: no record to read
            if _has_footer(stream, size):
                try:
                    summary = reader.get_summary()
                except _DAMAGE:
                    summary = None
                if summary is not None and summary.statistics is not None:
                    found.complete = True
                    found.summary = summary
                    found.schemas = dict(summary.schemas)
                    found.channels = dict(summary.channels)
                    found.compressions = {c.compression for c in summary.chunk_indexes}
        return found

    def metadata_records(self) -> list:
        """Return the file's MCAP metadata records (mcap reads them)."""
        with open(self.path, 'rb') as stream:
            try:
                if self.complete:
                    return list(SeekingReader(stream).iter_metadata())
                return [r for _, r in self._records(stream) if isinstance(r, Metadata)]
            except _DAMAGE as error:
                raise BagError(f'{self.path}: metadata records unreadable ({error})') from None

    def _records(self, stream):
        """Yield the top-level records of a file up to the first cut-off or damaged one."""
        reader = StreamReader(stream, emit_chunks=True, validate_crcs=False)
        records = reader.records
        last_end = len(_MAGIC)
        while True:
            try:
                record = next(records)
            except StopIteration:
                self.stopped = self.stopped or 'end of file'
                return
            except (EndOfFile, EOFError, struct.error):
                self.stopped = f'a record cut off at byte {last_end}'
                return
            except _DAMAGE as error:
                self.stopped = f'a record damaged ({error}) at byte {last_end}'
                return
            start, last_end = last_end, stream.tell()
            yield start, record

    def raw_messages(self, wanted_channels=None, ordered: bool = True, indexed: bool = True):
        """
        Yield _Raw messages, in log time order (``ordered``) or in file order.

        A finished file is read chunk by chunk from its chunk indexes (chunks holding none of
        ``wanted_channels`` are skipped), raising `BagError` at a damaged chunk; a file
        without summary, or any file when not ``indexed``, from its start up to its last
        whole record (`stopped` tells why it stops).
        """
        with open(self.path, 'rb') as stream:
            if indexed and self.complete and self.summary.chunk_indexes:
                batches = self._indexed_batches(stream, wanted_channels, ordered)
            else:
                batches = self._streamed_batches(stream)
            if not ordered:
                for _, items in batches:
                    for entry in items:
                        yield entry[2]
                return
            yield from _ordered(batches)

    def _indexed_batches(self, stream, wanted, ordered):
        indexes = list(self.summary.chunk_indexes)
        if ordered:
            indexes.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
        else:
            indexes.sort(key=lambda c: c.chunk_start_offset)
        for index in indexes:
            if wanted is not None and index.message_index_offsets and not any(
                    channel in wanted for channel in index.message_index_offsets):
                continue
            stream.seek(index.chunk_start_offset + 9)
            try:
                chunk = Chunk.read(ReadDataStream(stream))
                messages, _, _ = _chunk_records(chunk, index.chunk_start_offset, wanted=wanted)
            except (_DAMAGE + (BagError,)) as error:
                raise BagError(
                    f'{self.path} is damaged ({error}); `pendulum3d bag reindex '
                    f'{self.path.parent}` keeps what is whole') from None
            if not messages:
                continue
            yield min(m[0] for m in messages), messages

    def _streamed_batches(self, stream):
        for start, record in self._records(stream):
            if isinstance(record, Chunk):
                self.compressions.add(record.compression)
                try:
                    messages, schemas, channels = _chunk_records(record, start)
                except (_DAMAGE + (BagError,)) as error:
                    self.stopped = f'a damaged chunk ({error})'
                    return
                for schema in schemas:
                    self.schemas.setdefault(schema.id, schema)
                for channel in channels:
                    self.channels.setdefault(channel.id, channel)
                if messages:
                    yield min(m[0] for m in messages), messages
            elif isinstance(record, Message):
                yield record.log_time, [(record.log_time, start << 32, _Raw(
                    record.channel_id, record.sequence, record.log_time,
                    record.publish_time, record.data))]
            elif isinstance(record, Schema):
                self.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                self.channels.setdefault(record.id, record)
            elif isinstance(record, Header):
                self.header = record

    def channel_ids(self, topics) -> set:
        """Return the ids of the channels of ``topics`` (all when None) known so far."""
        return {cid for cid, c in self.channels.items() if topics is None or c.topic in topics}

    def messages(self, topics=None):
        """Yield the file's `BagMessage` in log time order, of ``topics`` (default all)."""
        wanted = None if topics is None else set(topics)
        channels = None if wanted is None or not self.complete else self.channel_ids(wanted)
        cache = {}
        for raw in self.raw_messages(channels):
            known = cache.get(raw.channel_id)
            if known is None:
                known = cache[raw.channel_id] = self._described(raw.channel_id, wanted)
            if known is False:
                continue
            topic, type_name, schema = known
            yield BagMessage(topic, type_name, raw.log_time, raw.publish_time, raw.data,
                             schema)

    def _described(self, channel_id: int, wanted):
        channel = self.channels.get(channel_id)
        if channel is None:
            raise BagError(f'{self.path}: a message on channel {channel_id}, which the file '
                           'never defines')
        if wanted is not None and channel.topic not in wanted:
            return False
        schema = self.schemas.get(channel.schema_id)
        if schema is None:
            return channel.topic, '', None
        return channel.topic, schema.name, BagSchema(
            schema.name, schema.encoding, schema.data.decode('utf-8', errors='replace'))

    def message_index_times(self, stream, index, channel_id):
        """Return the log times a chunk's message index lists for a channel (mcap reads it)."""
        offset = index.message_index_offsets.get(channel_id)
        if offset is None:
            return []
        stream.seek(offset)
        record = next(StreamReader(stream, skip_magic=True).records)
        if not isinstance(record, MessageIndex):
            raise BagError(f'{self.path}: no message index at byte {offset}')
        return [entry[0] for entry in record.records]


def _has_footer(stream, size: int) -> bool:
    # Hand-written on purpose: a cut-off file ends in arbitrary bytes, which mcap's
    # get_summary would parse as a footer; the trailing magic tells first whether there is one.
    if size < len(_MAGIC) * 2 + _FOOTER_RECORD_SIZE:
        return False
    stream.seek(size - len(_MAGIC) - _FOOTER_RECORD_SIZE)
    tail = stream.read()
    stream.seek(0)
    return tail[0] == Opcode.FOOTER and tail[-len(_MAGIC):] == _MAGIC


# --------------------------------------------------------------------------------------------
# The whole bag


def open_files(bag) -> list:
    """Return the `McapFile` of each file of a bag (their summaries read), in bag order."""
    return [McapFile.read(path) for path in bag_files(bag)]


def _in_sequence(files) -> bool:
    """Tell whether finished files follow each other in log time (no merge needed)."""
    previous = None
    for found in files:
        if not found.complete:
            return False
        stats = found.summary.statistics
        if not stats.message_count:
            continue
        if previous is not None and stats.message_start_time < previous:
            return False
        previous = stats.message_end_time
    return True


def read_messages(bag, topics=None):
    """
    Iterate over a bag's messages as `BagMessage`, in log time order, every file of it.

    Messages of equal log time come in file order (and in the order of the bag's files).
    A file whose recording was killed is read up to its last complete chunk.

    :param bag: the bag folder (or one .mcap file).
    :param topics: topic names to keep; default all.
    :raises BagError: when the bag is missing, or a finished file is damaged.
    """
    files = open_files(bag)
    if len(files) == 1 or _in_sequence(files):
        for found in files:
            yield from found.messages(topics)
        return
    yield from heapq.merge(*(found.messages(topics) for found in files),
                           key=attrgetter('log_time'))
