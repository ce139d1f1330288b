"""Writing a rosbag2-layout MCAP bag (`BagWriter`), chunked, refusing to overwrite."""

import contextlib
from dataclasses import dataclass
import errno
import os
from pathlib import Path
import threading
import time

from mcap.writer import CompressionType
from mcap.writer import IndexType
from mcap.writer import Writer
from pendulum3d_ros import ROS_DISTRO
from pendulum3d_ros.bag.metadata import (_bag_metadata, _dump_yaml, _write_metadata_yaml,
                                         FileEntry, load_qos_profiles, SERIALIZATION_FORMAT)
from pendulum3d_ros.bag.schema import installed_type_hash, schema_for
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.core.node_param_table import COMPRESSIONS, Recording

#: Default chunk size in bytes (the MCAP C++ writer's default, used by rosbag2): the recorder's.
DEFAULT_CHUNK_SIZE = Recording.chunk_size
#: Default flush period in seconds, the most a hard kill can lose: the recorder's.
DEFAULT_FLUSH_PERIOD = Recording.flush_period
#: Chunk compressions `BagWriter` offers: a run's (`RunSpec.compression`).
_COMPRESSION_TYPES = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD}


def check_compression(compression: str) -> None:
    """Refuse (BagError) a chunk compression `BagWriter` does not offer."""
    if compression not in COMPRESSIONS:
        raise BagError(f'compression must be one of {", ".join(COMPRESSIONS)}, '
                       f'not {compression!r}')


def _ros_distro() -> str:
    return os.environ.get('ROS_DISTRO') or ROS_DISTRO


def _library() -> str:
    from mcap import __version__ as mcap_version
    return f'pendulum3d_ros; mcap-python {mcap_version}'


@dataclass
class _Topic:
    name: str
    type_name: str
    offered_qos_profiles: str
    type_hash: str
    schema: tuple
    channel_id: int = 0      # in the file being written
    message_count: int = 0   # over every file
    sequence: int = 0


class _McapBag:
    """One MCAP file being written, with the counts metadata.yaml lists for it."""

    def __init__(self, stream, relative_file: str, compression: str, chunk_size: int,
                 library: str):
        self._stream = stream
        self._writer = Writer(
            stream, chunk_size=chunk_size, compression=_COMPRESSION_TYPES[compression],
            index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
            use_chunking=True, use_statistics=True, use_summary_offsets=True,
            enable_crcs=True)
        self._writer.start(profile='ros2', library=library)
        self._schema_ids = {}
        self.entry = FileEntry(relative_file)

    @property
    def size(self) -> int:
        """Return the bytes written to the file so far (the open chunk not counted)."""
        return self._stream.tell()

    def add_channel(self, topic: _Topic) -> int:
        """Register a topic's schema (once per type) and channel; return the channel id."""
        schema_id = self._schema_ids.get(topic.type_name)
        if schema_id is None and not topic.type_name and not topic.schema[1]:
            schema_id = 0          # a channel without schema (MCAP allows it), kept so
        elif schema_id is None:
            encoding, text = topic.schema
            data = text if isinstance(text, bytes) else text.encode('utf-8')
            schema_id = self._writer.register_schema(topic.type_name, encoding, data)
            self._schema_ids[topic.type_name] = schema_id
        return self._writer.register_channel(
            topic.name, SERIALIZATION_FORMAT, schema_id,
            {'offered_qos_profiles': topic.offered_qos_profiles,
             'topic_type_hash': topic.type_hash})

    def write(self, channel_id: int, data, log_time: int, publish_time: int,
              sequence: int) -> None:
        self._writer.add_message(channel_id, log_time, data, publish_time, sequence)
        self.entry.add(log_time)

    def flush(self) -> None:
        self._writer.flush()

    def finish(self, metadata: dict) -> None:
        """Write the rosbag2 metadata record (the bag's ``metadata``) and the summary."""
        self._writer.flush()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(metadata)})
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())


class _Topics:
    """The topics of a bag being written, over all its files."""

    def __init__(self):
        self.by_name = {}

    def add(self, name, type_name, offered_qos_profiles, topic_type_hash,
            schema=None) -> tuple:
        """Return (topic, new) for a topic; refuse one already added with another type."""
        existing = self.by_name.get(name)
        if existing is not None:
            if existing.type_name != type_name:
                raise BagError(
                    f'topic {name} is already recorded as {existing.type_name}, not {type_name}')
            return existing, False
        load_qos_profiles(offered_qos_profiles)  # refuse what metadata.yaml could not hold
        if schema is None:
            schema = schema_for(type_name) if type_name else ('', b'')
        topic = _Topic(name, type_name, offered_qos_profiles, topic_type_hash, schema)
        self.by_name[name] = topic
        return topic, True


class BagWriter:
    """
    Write a rosbag2-layout MCAP bag; use as a context manager.

    ``with BagWriter('runs/x') as bag:`` creates ``runs/x/`` with ``x_0.mcap`` (refusing, with
    `BagError`, when ``runs/x`` exists); `close` (also on leaving the block, whatever the
    reason) writes the summary, the rosbag2 metadata record and ``metadata.yaml``.

    Splitting, as ``ros2 bag record --max-bag-size/--max-bag-duration`` splits: before a
    message is written, the file is finished (summary, rosbag2 metadata record: a complete
    MCAP) and ``x_1.mcap``, ``x_2.mcap`` ... started, holding every topic's schema and channel
    again, when the file already holds ``max_bag_size`` bytes (its written chunks: the open
    chunk, at most ``chunk_size``, counts once written) or the message's log time is more than
    ``max_bag_duration`` after the file's first. metadata.yaml, written by `close`, lists
    every file; a recording killed before has none, and the files are read in ``_N`` order.

    :param path: the bag folder to create.
    :param compression: chunk compression, ``'none'`` or ``'zstd'``.
    :param chunk_size: bytes of messages after which a chunk is closed.
    :param flush_period: seconds after which an open chunk is closed and written out even
        when not full (by `write` or `maybe_flush`); a hard kill loses at most this much.
        ``None`` closes chunks by size only.
    :param ros_distro: written to metadata.yaml; default $ROS_DISTRO, else the package's
        (``pendulum3d_ros.ROS_DISTRO``).
    :param custom_data: string pairs for metadata.yaml's ``custom_data``.
    :param clock: monotonic clock (s) for the flush period.
    :param max_bag_size: bytes after which a file is split off; 0 never.
    :param max_bag_duration: seconds of log time after which a file is split off; 0 never.

    Writes are serialized by a lock, so a timer thread may call `maybe_flush`.
    """

    def __init__(self, path, *, compression: str = 'none',
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_period=DEFAULT_FLUSH_PERIOD, ros_distro=None, custom_data=None,
                 clock=time.monotonic, max_bag_size: int = 0, max_bag_duration: float = 0.0):
        check_compression(compression)
        if int(chunk_size) <= 0:
            raise BagError(f'chunk_size must be positive, not {chunk_size}')
        if flush_period is not None and not flush_period > 0.0:
            raise BagError(f'flush_period must be positive (s), not {flush_period}')
        if int(max_bag_size) < 0:
            raise BagError(f'max_bag_size must be 0 (no split) or positive (bytes), not '
                           f'{max_bag_size}')
        if not float(max_bag_duration) >= 0.0 or float(max_bag_duration) == float('inf'):
            raise BagError(f'max_bag_duration must be 0 (no split) or positive (s), not '
                           f'{max_bag_duration}')
        self._path = Path(path)
        if not self._path.name:
            raise BagError(f'bag path {str(path)!r} has no folder name')
        self._compression = compression
        self._chunk_size = int(chunk_size)
        self._flush_period = flush_period
        self._ros_distro = ros_distro or _ros_distro()
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._clock = clock
        self._max_bag_size = int(max_bag_size)
        self._max_bag_duration_ns = int(round(float(max_bag_duration) * 1e9))
        self._lock = threading.Lock()
        self._topics = _Topics()
        self._files = []          # FileEntry of each finished file
        self._bag = None
        self._stream = None
        self._last_flush = 0.0
        self._metadata = None
        self.failure = None       # the BagError that stopped the bag, if one did

    @contextlib.contextmanager
    def _io(self):
        """Turn an OSError (disk full, folder removed) into a BagError; the bag is failed."""
        try:
            yield
        except OSError as error:
            self.failure = BagError(
                f'cannot write bag {self._path}: {error}; the files hold every message up to '
                'their last complete chunk (`pendulum3d bag reindex` finishes them)')
            raise self.failure from None

    @property
    def path(self) -> Path:
        """Return the bag folder."""
        return self._path

    def _file_path(self, number: int) -> Path:
        return self._path / f'{self._path.name}_{number}.mcap'

    @property
    def files(self) -> list:
        """Return the paths of the MCAP files started so far, in order."""
        count = len(self._files) + (self._bag is not None)
        return [self._file_path(number) for number in range(count)]

    @property
    def message_count(self) -> int:
        """Return the number of messages written so far."""
        return sum(t.message_count for t in self._topics.by_name.values())

    @property
    def closed(self) -> bool:
        """Tell whether the bag is not being written (before `start`, after `close`)."""
        return self._bag is None

    def topics(self) -> dict:
        """Return topic name -> (type, message count) of the topics added so far."""
        if self._bag is None:
            return {}
        return {t.name: (t.type_name, t.message_count) for t in self._topics.by_name.values()}

    def start(self) -> 'BagWriter':
        """
        Create the bag folder and start the MCAP file.

        :raises BagError: when the path exists (a bag is never overwritten) or cannot be
            created.
        """
        if self._bag is not None or self._metadata is not None:
            raise BagError(f'bag {self._path} was already started')
        if self._path.exists() or self._path.is_symlink():
            raise BagError(
                f'{self._path} already exists; refusing to overwrite a bag '
                '(choose another output or remove it first)')
        try:
            self._path.mkdir(parents=True)
        except FileExistsError:
            raise BagError(
                f'{self._path} already exists; refusing to overwrite a bag') from None
        except OSError as error:
            raise BagError(f'cannot create bag folder {self._path}: {error}') from None
        self._open_file()
        self._last_flush = self._clock()
        return self

    def _open_file(self) -> None:
        path = self._file_path(len(self._files))
        self._stream = open(path, 'xb')
        self._bag = _McapBag(self._stream, path.name, self._compression, self._chunk_size,
                             _library())
        for topic in self._topics.by_name.values():
            topic.channel_id = self._bag.add_channel(topic)
        self._stream.flush()

    def _bag_metadata(self, files) -> dict:
        return _bag_metadata(self._topics.by_name.values(), files, self._ros_distro,
                             self._custom_data)

    def _finish_file(self) -> dict:
        """Finish the file being written; return the bag metadata as of then."""
        bag, self._bag = self._bag, None
        metadata = self._bag_metadata(self._files + [bag.entry])
        try:
            bag.finish(metadata)
        finally:
            self._stream.close()
        self._files.append(bag.entry)
        return metadata

    def _split_due(self, log_time: int) -> bool:
        entry = self._bag.entry
        if not entry.message_count:
            return False
        if self._max_bag_size and self._bag.size >= self._max_bag_size:
            return True
        return bool(self._max_bag_duration_ns) and (
            log_time - entry.start > self._max_bag_duration_ns)

    def __enter__(self) -> 'BagWriter':
        """Start the bag (see `start`)."""
        return self.start()

    def __exit__(self, exc_type, exc, traceback) -> None:
        """Close the bag, whatever ended the block."""
        self.close()

    def _require_open(self) -> _McapBag:
        if self._bag is None:
            raise BagError(f'bag {self._path} is not started, or already closed')
        return self._bag

    def add_topic(self, name: str, type_name: str, offered_qos_profiles_yaml: str = '',
                  type_hash: str = '', schema=None) -> None:
        """
        Add a topic: a schema for its type (once per type) and a channel.

        :param name: the full topic name, e.g. ``/state``.
        :param type_name: ``pkg/msg/Type``.
        :param offered_qos_profiles_yaml: the publishers' QoS as `dump_qos_profiles` writes
            it ('' or '[]' when unknown).
        :param type_hash: ``RIHS01_<hex>``; '' looks it up in the installed type description.
        :param schema: ``(encoding, text)``; default the installed definition (`schema_for`).
        :raises BagError: when the topic was added with another type.
        """
        with self._lock:
            bag = self._require_open()
            topic, new = self._topics.add(
                name, type_name, offered_qos_profiles_yaml or '[]',
                type_hash or installed_type_hash(type_name), schema)
            if new:
                topic.channel_id = bag.add_channel(topic)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns=None) -> None:
        """
        Write one serialized (CDR) message.

        :param topic: a topic added with `add_topic`.
        :param data: the CDR bytes, encapsulation header included.
        :param log_time_ns: receive time, ns.
        :param publish_time_ns: the message's stamp, ns; default the log time.
        """
        with self._lock, self._io():
            self._require_open()
            entry = self._topics.by_name.get(topic)
            if entry is None:
                raise BagError(f'topic {topic} was not added to bag {self._path}')
            log_time = int(log_time_ns)
            publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
            if self._split_due(log_time):
                self._finish_file()
                self._open_file()
                self._last_flush = self._clock()
            entry.sequence = (entry.sequence + 1) & 0xFFFFFFFF
            self._bag.write(entry.channel_id, data, log_time, publish_time, entry.sequence)
            entry.message_count += 1
            self._flush_if_due()

    def _flush_if_due(self) -> None:
        if self._flush_period is None:
            return
        now = self._clock()
        if now - self._last_flush >= self._flush_period:
            self._bag.flush()
            self._last_flush = now
            self._check_in_place()

    def _check_in_place(self) -> None:
        """Raise OSError if the file being written is no longer at its path (removed, moved)."""
        path = self._file_path(len(self._files))
        try:
            moved = os.stat(path).st_ino != os.fstat(self._stream.fileno()).st_ino
        except FileNotFoundError:
            moved = True
        if moved:
            raise OSError(errno.ENOENT, 'the file was removed or moved while it was written',
                          str(path))

    def maybe_flush(self) -> None:
        """Close and write out the open chunk if the flush period has passed."""
        with self._lock, self._io():
            if self._bag is not None:
                self._flush_if_due()

    def flush(self) -> None:
        """Close and write out the open chunk now."""
        with self._lock, self._io():
            self._require_open().flush()
            self._last_flush = self._clock()

    def close(self) -> dict:
        """
        Finish the bag: summary, rosbag2 metadata record, metadata.yaml (idempotent).

        :returns: the ``rosbag2_bagfile_information`` mapping written; None after a failure
            (`failure`), when the file is left as it was (readable up to its last chunk).
        """
        with self._lock:
            if self._bag is None:
                return self._metadata
            if self.failure is not None:
                self._bag = None
                with contextlib.suppress(OSError):
                    self._stream.close()
                return None
        with self._lock, self._io():
            self._metadata = self._finish_file()
            _write_metadata_yaml(self._path, self._metadata)
            return self._metadata
