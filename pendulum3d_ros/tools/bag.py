"""
Recording to and reading from rosbag2-layout MCAP bags, without ROS.

A bag is a folder ``NAME/`` holding ``metadata.yaml`` and ``NAME_0.mcap``, laid out as
``ros2 bag record -s mcap`` (rosbag2 Jazzy, rosbag2_storage_mcap) lays it out:

- MCAP header profile ``ros2``; one schema per message type, encoding ``ros2msg``, whose text
  is built as rosbag2_storage_mcap's ``MessageDefinitionCache::get_full_text`` builds it: the
  type's ``.msg`` file, then each dependency once, depth first in sorted order, each after a
  newline, a line of 80 ``=`` and ``MSG: pkg/Type`` (see `message_definition`);
- channels with message encoding ``cdr`` and the metadata ``offered_qos_profiles`` (YAML, as
  rosbag2's ``serialize_rclcpp_qos_vector`` writes it for metadata version 9: policies as
  lower-case names, durations as ``sec``/``nsec``) and ``topic_type_hash`` (``RIHS01_<hex>``);
- log time = receive time, publish time = the message's stamp;
- chunked (zstd or uncompressed), with message indexes, chunk indexes, statistics and summary;
- a metadata record named ``rosbag2`` whose ``serialized_metadata`` is the bag metadata YAML;
- ``metadata.yaml`` version 9 with the keys rosbag2 writes under
  ``rosbag2_bagfile_information``.

`BagWriter` writes a bag and refuses to overwrite one. A chunk is closed at least every flush
period, so a process killed hard loses at most that much; `reindex` rebuilds the summary and
``metadata.yaml`` of such a bag from its complete chunks. `read_messages`, `info`,
`export_csv`, `decode` and `flatten` read bags for the other tools. Nothing here imports rclpy
at module level: `decode` imports ``rclpy.serialization`` when first called (no ``rclpy.init``
and no DDS needed).
"""

from dataclasses import dataclass
from dataclasses import field as dataclass_field
from dataclasses import fields as dataclass_fields
from dataclasses import is_dataclass
import datetime
import functools
import importlib
import io
import json
import os
from pathlib import Path
import re
import struct
import sys
import threading
import time
from typing import NamedTuple

from ament_index_python.packages import get_package_share_directory
from ament_index_python.packages import PackageNotFoundError
from mcap.data_stream import ReadDataStream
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
from mcap.stream_reader import breakup_chunk
from mcap.writer import CompressionType
from mcap.writer import IndexType
from mcap.writer import Writer
from pendulum3d_ros.exceptions import BagError
import yaml
import zstandard

#: Storage identifier written to metadata.yaml, as rosbag2_storage_mcap names itself.
STORAGE_ID = 'mcap'
#: The metadata.yaml version rosbag2 Jazzy writes.
METADATA_VERSION = 9
#: Message encoding of every channel.
SERIALIZATION_FORMAT = 'cdr'
#: Default chunk size in bytes (the MCAP C++ writer's default, used by rosbag2).
DEFAULT_CHUNK_SIZE = 768 * 1024
#: Default flush period in seconds: the most a hard kill can lose.
DEFAULT_FLUSH_PERIOD = 1.0
#: Chunk compressions `BagWriter` offers.
COMPRESSIONS = ('none', 'zstd')
#: RMW_DURATION_INFINITE as rosbag2 writes it.
INFINITE_DURATION_NS = 2 ** 63 - 1

_COMPRESSION_TYPES = {'none': CompressionType.NONE, 'zstd': CompressionType.ZSTD}
_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_RECORD_SIZE = 1 + 8 + 20
_RECORD_PREFIX = 1 + 8
_DELIMITER = '=' * 80 + '\n'
# The regular expressions of rosbag2_storage_mcap/src/message_definition_cache.cpp.
_PACKAGE_TYPENAME = re.compile(
    r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_FIELD_TYPE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
_PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string'))
_MAX_DEPTH = 50
_STAMP_TYPE = 'builtin_interfaces/Time'
# Errors that mean "the bytes from here on are not a complete, valid MCAP record".
_DAMAGE = (McapError, struct.error, ValueError, zstandard.ZstdError, EOFError)


# --------------------------------------------------------------------------------------------
# Message definitions


def share_directory(package: str) -> Path:
    """
    Return the ``share/<package>`` folder of an installed ROS package.

    The ament index (AMENT_PREFIX_PATH) is asked first; on the pip path the wheels' prefix
    (``sys.prefix``) is tried too, so that the folder is found even with AMENT_PREFIX_PATH
    unset.
    """
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError, OSError):     # OSError: AMENT_PREFIX_PATH unset
        candidate = Path(sys.prefix) / 'share' / package
        if candidate.is_dir():
            return candidate
    raise BagError(
        f'package {package!r} is not installed (no share/{package} under AMENT_PREFIX_PATH '
        f'or {sys.prefix})')


def _split_type_name(type_name: str):
    match = _PACKAGE_TYPENAME.match(type_name)
    if match is None:
        raise BagError(f'type name {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), (match.group(2) or 'msg/').rstrip('/'), match.group(3)


@functools.lru_cache(maxsize=None)
def _definition_file(type_name: str, extension: str) -> str:
    package, namespace, name = _split_type_name(type_name)
    path = share_directory(package) / namespace / f'{name}{extension}'
    try:
        return path.read_bytes().decode('utf-8')
    except FileNotFoundError:
        raise BagError(f'no {extension} definition of {type_name} ({path})') from None


def _msg_dependencies(text: str, package: str) -> list:
    dependencies = set()
    for match in _MSG_FIELD_TYPE.finditer(text):
        type_name = match.group(1)
        if type_name in _PRIMITIVE_TYPES:
            continue
        dependencies.add(type_name if '/' in type_name else f'{package}/{type_name}')
    return sorted(dependencies)


def _idl_dependencies(text: str) -> list:
    return sorted({match.group(1) for match in _IDL_FIELD_TYPE.finditer(text)})


def _full_text(root: str, extension: str, label: str) -> str:
    seen = set()

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f'reached the maximum depth resolving the definition of {root}')
        text = _definition_file(type_name, extension)
        if extension == '.msg':
            dependencies = _msg_dependencies(text, _split_type_name(type_name)[0])
        else:
            dependencies = _idl_dependencies(text)
        result = text
        for dependency in dependencies:
            if dependency not in seen:
                seen.add(dependency)
                result += '\n' + _DELIMITER + f'{label}: {dependency}\n'
                result += append(dependency, depth - 1)
        return result

    return append(root, _MAX_DEPTH)


@functools.lru_cache(maxsize=None)
def message_definition(type_name: str) -> str:
    """
    Return the ``ros2msg`` schema text of a message type, exactly as rosbag2 writes it.

    This is rosbag2_storage_mcap's ``MessageDefinitionCache::get_full_text``: the type's
    ``.msg`` file from ``share/<pkg>/msg/``, then for each dependency not yet written, in the
    sorted order of the field types found by rosbag2's regular expression and depth first, a
    newline, a line of 80 ``=``, ``MSG: pkg/Type`` and that type's own full text.

    :param type_name: ``pkg/msg/Type`` (``pkg/Type`` is accepted too).
    :raises BagError: when the type or one of its dependencies has no ``.msg`` file.
    """
    return _full_text(type_name, '.msg', 'MSG')


@functools.lru_cache(maxsize=None)
def schema_for(type_name: str) -> tuple:
    """
    Return ``(encoding, text)`` of the MCAP schema rosbag2 writes for a type.

    ``ros2msg`` with `message_definition` when the ``.msg`` files exist; else, as rosbag2
    falls back, ``ros2idl`` from the ``.idl`` files (``IDL:`` delimiters); else an empty
    schema with an empty encoding.
    """
    try:
        return 'ros2msg', message_definition(type_name)
    except BagError:
        pass
    try:
        header = _DELIMITER + f'IDL: {type_name}\n'
        return 'ros2idl', header + _full_text(type_name, '.idl', 'IDL')
    except BagError:
        return '', ''


@functools.lru_cache(maxsize=None)
def installed_type_hash(type_name: str) -> str:
    """
    Return the ``RIHS01_<hex>`` type hash of an installed type, '' when it is unknown.

    Read from the ``share/<pkg>/msg/<Type>.json`` type description the message packages
    install; the recorder prefers the hash the publishers announce.
    """
    try:
        package, namespace, name = _split_type_name(type_name)
        path = share_directory(package) / namespace / f'{name}.json'
        description = json.loads(path.read_text(encoding='utf-8'))
    except (BagError, OSError, ValueError):
        return ''
    full_name = f'{package}/{namespace}/{name}'
    for entry in description.get('type_hashes', ()):
        if entry.get('type_name') == full_name:
            return str(entry.get('hash_string', ''))
    return ''


def _first_field_type(text: str, package: str):
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        parts = line.split()
        if len(parts) < 2 or '=' in parts[1]:
            continue  # a constant, not a field
        field_type = parts[0]
        if '[' in field_type or '<' in field_type:
            return None
        if field_type in _PRIMITIVE_TYPES:
            return field_type
        if field_type == 'Header':
            return 'std_msgs/Header'
        return field_type if '/' in field_type else f'{package}/{field_type}'
    return None


@functools.lru_cache(maxsize=None)
def has_leading_stamp(type_name: str) -> bool:
    """
    Tell whether a message begins with a builtin_interfaces/Time (a Header's stamp, a Clock).

    Such a message's stamp is the first 8 bytes after the 4-byte CDR encapsulation header
    (int32 sec, uint32 nanosec), which `leading_stamp_ns` reads without decoding.
    """
    current = type_name
    for _ in range(_MAX_DEPTH):
        try:
            package = _split_type_name(current)[0]
            text = _definition_file(current, '.msg')
        except BagError:
            return False
        first = _first_field_type(text, package)
        if first is None or first in _PRIMITIVE_TYPES:
            return False
        if _split_type_name(first)[0::2] == tuple(_STAMP_TYPE.split('/')):
            return True
        current = first
    return False


def leading_stamp_ns(data: bytes) -> int:
    """
    Return, in ns, the stamp a CDR message begins with (see `has_leading_stamp`).

    The encapsulation header's second byte gives the byte order (1: little endian). A stamp
    before the epoch reads as 0, since MCAP times are unsigned.
    """
    order = '<' if data[1] & 1 else '>'
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    return max(0, sec * 1_000_000_000 + nanosec)


# --------------------------------------------------------------------------------------------
# QoS profiles


def _duration(nanoseconds: int) -> dict:
    return {'sec': nanoseconds // 1_000_000_000, 'nsec': nanoseconds % 1_000_000_000}


def qos_profile_dict(
        history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
        durability: str = 'volatile', deadline_ns: int = INFINITE_DURATION_NS,
        lifespan_ns: int = INFINITE_DURATION_NS, liveliness: str = 'automatic',
        liveliness_lease_duration_ns: int = INFINITE_DURATION_NS,
        avoid_ros_namespace_conventions: bool = False) -> dict:
    """
    Return one offered QoS profile in rosbag2's version 9 form.

    Policies are the lower-case rmw names (``keep_last``, ``reliable``, ``transient_local``,
    ``automatic``, ``unknown`` ...); durations are ``{sec, nsec}``; the keys come in
    rosbag2's order.
    """
    return {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': _duration(deadline_ns),
        'lifespan': _duration(lifespan_ns),
        'liveliness': liveliness,
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def dump_qos_profiles(profiles) -> str:
    """
    Serialize offered QoS profiles as rosbag2 writes the channel's ``offered_qos_profiles``.

    A YAML block sequence of mappings, no trailing newline (yaml-cpp's ``YAML::Dump``);
    ``[]`` when there are none.
    """
    profiles = list(profiles)
    if not profiles:
        return '[]'
    return yaml.dump(profiles, Dumper=_Dumper, sort_keys=False,
                     default_flow_style=False).rstrip('\n')


def load_qos_profiles(text: str) -> list:
    """Parse an ``offered_qos_profiles`` YAML string into a list of profile mappings."""
    if not text:
        return []
    try:
        profiles = yaml.safe_load(text)
    except yaml.YAMLError as error:
        raise BagError(f'offered_qos_profiles is not valid YAML: {error}') from None
    if profiles is None:
        return []
    if not isinstance(profiles, list):
        raise BagError('offered_qos_profiles must be a YAML sequence of profiles')
    return profiles


class _Dumper(yaml.SafeDumper):
    """YAML in yaml-cpp's layout: sequences indented under their key, null as ``~``."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


_Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def _dump_yaml(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True)


# --------------------------------------------------------------------------------------------
# Writing


def _ros_distro() -> str:
    return os.environ.get('ROS_DISTRO') or 'jazzy'


def _library() -> str:
    from mcap import __version__ as mcap_version
    return f'pendulum3d_ros; mcap-python {mcap_version}'


@dataclass
class _Topic:
    name: str
    type_name: str
    offered_qos_profiles: str
    type_hash: str
    channel_id: int
    message_count: int = 0
    sequence: int = 0


def _bag_metadata(topics, message_count, start, end, relative_file, ros_distro,
                  custom_data) -> dict:
    """Return the ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order."""
    if not message_count:
        start = end = 0
    duration = {'nanoseconds': end - start}
    starting_time = {'nanoseconds_since_epoch': start}
    return {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': duration,
        'starting_time': starting_time,
        'message_count': message_count,
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': topic.name,
                    'type': topic.type_name,
                    'serialization_format': SERIALIZATION_FORMAT,
                    'offered_qos_profiles': load_qos_profiles(topic.offered_qos_profiles),
                    'type_description_hash': topic.type_hash,
                },
                'message_count': topic.message_count,
            }
            for topic in topics
        ],
        # Chunk compression lives inside the MCAP file; rosbag2 leaves these empty then.
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [relative_file],
        'files': [{
            'path': relative_file,
            'starting_time': dict(starting_time),
            'duration': dict(duration),
            'message_count': message_count,
        }],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def _write_metadata_yaml(bag_dir: Path, metadata: dict) -> None:
    target = bag_dir / 'metadata.yaml'
    temporary = bag_dir / '.metadata.yaml.tmp'
    temporary.write_text(_dump_yaml({'rosbag2_bagfile_information': metadata}),
                         encoding='utf-8')
    os.replace(temporary, target)


class _McapBag:
    """One MCAP file being written, with the bookkeeping metadata.yaml needs."""

    def __init__(self, stream, relative_file: str, compression: str, chunk_size: int,
                 ros_distro: str, custom_data, library: str):
        self._stream = stream
        self._relative_file = relative_file
        self._ros_distro = ros_distro
        self._custom_data = dict(custom_data or {})
        self._writer = Writer(
            stream, chunk_size=chunk_size, compression=_COMPRESSION_TYPES[compression],
            index_types=IndexType.ALL, repeat_channels=True, repeat_schemas=True,
            use_chunking=True, use_statistics=True, use_summary_offsets=True,
            enable_crcs=True)
        self._writer.start(profile='ros2', library=library)
        self._schema_ids = {}
        self.topics = {}
        self.message_count = 0
        self.start_time = 0
        self.end_time = 0

    def add_topic(self, name, type_name, offered_qos_profiles, topic_type_hash,
                  schema=None) -> _Topic:
        existing = self.topics.get(name)
        if existing is not None:
            if existing.type_name != type_name:
                raise BagError(
                    f'topic {name} is already recorded as {existing.type_name}, not {type_name}')
            return existing
        load_qos_profiles(offered_qos_profiles)  # refuse what metadata.yaml could not hold
        schema_id = self._schema_ids.get(type_name)
        if schema_id is None:
            encoding, text = schema if schema is not None else schema_for(type_name)
            data = text if isinstance(text, bytes) else text.encode('utf-8')
            schema_id = self._writer.register_schema(type_name, encoding, data)
            self._schema_ids[type_name] = schema_id
        channel_id = self._writer.register_channel(
            name, SERIALIZATION_FORMAT, schema_id,
            {'offered_qos_profiles': offered_qos_profiles, 'topic_type_hash': topic_type_hash})
        topic = _Topic(name, type_name, offered_qos_profiles, topic_type_hash, channel_id)
        self.topics[name] = topic
        return topic

    def write(self, topic: _Topic, data, log_time: int, publish_time: int,
              sequence=None) -> None:
        if sequence is None:
            topic.sequence = (topic.sequence + 1) & 0xFFFFFFFF
            sequence = topic.sequence
        self._writer.add_message(topic.channel_id, log_time, data, publish_time, sequence)
        topic.message_count += 1
        if self.message_count == 0:
            self.start_time = self.end_time = log_time
        else:
            self.start_time = min(self.start_time, log_time)
            self.end_time = max(self.end_time, log_time)
        self.message_count += 1

    def flush(self) -> None:
        self._writer.flush()

    def metadata(self) -> dict:
        return _bag_metadata(self.topics.values(), self.message_count, self.start_time,
                             self.end_time, self._relative_file, self._ros_distro,
                             self._custom_data)

    def finish(self) -> dict:
        """Write the rosbag2 metadata record and the summary; return the bag metadata."""
        metadata = self.metadata()
        self._writer.flush()
        self._writer.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(metadata)})
        self._writer.finish()
        self._stream.flush()
        os.fsync(self._stream.fileno())
        return metadata


class BagWriter:
    """
    Write a rosbag2-layout MCAP bag; use as a context manager.

    ``with BagWriter('runs/x') as bag:`` creates ``runs/x/`` with ``x_0.mcap`` (refusing, with
    `BagError`, when ``runs/x`` exists); `close` (also on leaving the block, whatever the
    reason) writes the summary, the rosbag2 metadata record and ``metadata.yaml``.

    :param path: the bag folder to create.
    :param compression: chunk compression, ``'none'`` or ``'zstd'``.
    :param chunk_size: bytes of messages after which a chunk is closed.
    :param flush_period: seconds after which an open chunk is closed and written out even
        when not full (by `write` or `maybe_flush`); a hard kill loses at most this much.
        ``None`` closes chunks by size only.
    :param ros_distro: written to metadata.yaml; default $ROS_DISTRO, else ``jazzy``.
    :param custom_data: string pairs for metadata.yaml's ``custom_data``.
    :param clock: monotonic clock (s) for the flush period.

    Writes are serialized by a lock, so a timer thread may call `maybe_flush`.
    """

    def __init__(self, path, *, compression: str = 'none',
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_period=DEFAULT_FLUSH_PERIOD, ros_distro=None, custom_data=None,
                 clock=time.monotonic):
        if compression not in COMPRESSIONS:
            raise BagError(f'compression must be one of {", ".join(COMPRESSIONS)}, '
                           f'not {compression!r}')
        if int(chunk_size) <= 0:
            raise BagError(f'chunk_size must be positive, not {chunk_size}')
        if flush_period is not None and not flush_period > 0.0:
            raise BagError(f'flush_period must be positive (s), not {flush_period}')
        self._path = Path(path)
        if not self._path.name:
            raise BagError(f'bag path {str(path)!r} has no folder name')
        self._compression = compression
        self._chunk_size = int(chunk_size)
        self._flush_period = flush_period
        self._ros_distro = ros_distro or _ros_distro()
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._clock = clock
        self._lock = threading.Lock()
        self._bag = None
        self._stream = None
        self._last_flush = 0.0
        self._metadata = None

    @property
    def path(self) -> Path:
        """Return the bag folder."""
        return self._path

    @property
    def mcap_path(self) -> Path:
        """Return the MCAP file inside the bag folder."""
        return self._path / f'{self._path.name}_0.mcap'

    @property
    def message_count(self) -> int:
        """Return the number of messages written so far."""
        return self._bag.message_count if self._bag is not None else 0

    @property
    def closed(self) -> bool:
        """Tell whether the bag is not being written (before `start`, after `close`)."""
        return self._bag is None

    def topics(self) -> dict:
        """Return topic name -> (type, message count) of the topics added so far."""
        if self._bag is None:
            return {}
        return {t.name: (t.type_name, t.message_count) for t in self._bag.topics.values()}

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
        self._stream = open(self.mcap_path, 'xb')
        self._bag = _McapBag(self._stream, self.mcap_path.name, self._compression,
                             self._chunk_size, self._ros_distro, self._custom_data,
                             _library())
        self._stream.flush()
        self._last_flush = self._clock()
        return self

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
                  type_hash: str = '') -> None:
        """
        Add a topic: a schema for its type (once per type) and a channel.

        :param name: the full topic name, e.g. ``/state``.
        :param type_name: ``pkg/msg/Type``.
        :param offered_qos_profiles_yaml: the publishers' QoS as `dump_qos_profiles` writes
            it ('' or '[]' when unknown).
        :param type_hash: ``RIHS01_<hex>``; '' looks it up in the installed type description.
        :raises BagError: when the topic was added with another type.
        """
        with self._lock:
            bag = self._require_open()
            bag.add_topic(name, type_name, offered_qos_profiles_yaml or '[]',
                          type_hash or installed_type_hash(type_name))

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns=None) -> None:
        """
        Write one serialized (CDR) message.

        :param topic: a topic added with `add_topic`.
        :param data: the CDR bytes, encapsulation header included.
        :param log_time_ns: receive time, ns.
        :param publish_time_ns: the message's stamp, ns; default the log time.
        """
        with self._lock:
            bag = self._require_open()
            entry = bag.topics.get(topic)
            if entry is None:
                raise BagError(f'topic {topic} was not added to bag {self._path}')
            log_time = int(log_time_ns)
            publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
            bag.write(entry, data, log_time, publish_time)
            self._flush_if_due()

    def _flush_if_due(self) -> None:
        if self._flush_period is None:
            return
        now = self._clock()
        if now - self._last_flush >= self._flush_period:
            self._bag.flush()
            self._last_flush = now

    def maybe_flush(self) -> None:
        """Close and write out the open chunk if the flush period has passed."""
        with self._lock:
            if self._bag is not None:
                self._flush_if_due()

    def flush(self) -> None:
        """Close and write out the open chunk now."""
        with self._lock:
            self._require_open().flush()
            self._last_flush = self._clock()

    def close(self) -> dict:
        """
        Finish the bag: summary, rosbag2 metadata record, metadata.yaml (idempotent).

        :returns: the ``rosbag2_bagfile_information`` mapping written.
        """
        with self._lock:
            if self._bag is None:
                return self._metadata
            bag, self._bag = self._bag, None
            try:
                self._metadata = bag.finish()
            finally:
                self._stream.close()
            _write_metadata_yaml(self._path, self._metadata)
            return self._metadata


# --------------------------------------------------------------------------------------------
# Reading


class BagMessage(NamedTuple):
    """One recorded message, still serialized."""

    topic: str
    type_name: str
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class _Scan:
    header: object = None
    schemas: dict = dataclass_field(default_factory=dict)
    channels: dict = dataclass_field(default_factory=dict)
    messages: list = dataclass_field(default_factory=list)
    metadata: list = dataclass_field(default_factory=list)
    compressions: set = dataclass_field(default_factory=set)
    chunks: int = 0
    complete: bool = False
    end_offset: int = 0
    stopped: str = ''


def _records_in(opcode: int, body: bytes) -> list:
    stream = ReadDataStream(io.BytesIO(body))
    if opcode == Opcode.CHUNK:
        chunk = Chunk.read(stream)
        return [chunk] + breakup_chunk(chunk, validate_crc=True)
    if opcode == Opcode.SCHEMA:
        return [Schema.read(stream)]
    if opcode == Opcode.CHANNEL:
        return [Channel.read(stream)]
    if opcode == Opcode.MESSAGE:
        return [Message.read(stream, len(body))]
    if opcode == Opcode.METADATA:
        return [Metadata.read(stream)]
    if opcode == Opcode.HEADER:
        return [Header.read(stream)]
    return []


def _scan(path: Path) -> _Scan:
    """
    Read an MCAP file linearly, keeping everything up to its last complete record.

    A chunk counts only when whole (its CRC checked); the scan stops at the first truncated or
    damaged record, so a file cut off by a hard kill yields every message of its complete
    chunks.
    """
    data = path.read_bytes()
    if data[:len(_MAGIC)] != _MAGIC:
        raise BagError(f'{path} is not an MCAP file (bad magic)')
    scan = _Scan()
    position = len(_MAGIC)
    scan.end_offset = position
    while True:
        if position == len(data):
            scan.stopped = 'end of file before the summary'
            break
        if position + _RECORD_PREFIX > len(data):
            scan.stopped = f'truncated record at byte {position}'
            break
        opcode = data[position]
        length = int.from_bytes(data[position + 1:position + _RECORD_PREFIX], 'little')
        end = position + _RECORD_PREFIX + length
        if end > len(data):
            scan.stopped = f'truncated record at byte {position}'
            break
        try:
            records = _records_in(opcode, data[position + _RECORD_PREFIX:end])
        except _DAMAGE as error:
            scan.stopped = f'damaged record at byte {position}: {error}'
            break
        for record in records:
            if isinstance(record, Chunk):
                scan.chunks += 1
                scan.compressions.add(record.compression)
            elif isinstance(record, Schema):
                scan.schemas.setdefault(record.id, record)
            elif isinstance(record, Channel):
                scan.channels.setdefault(record.id, record)
            elif isinstance(record, Message):
                scan.messages.append(record)
            elif isinstance(record, Metadata):
                scan.metadata.append(record)
            elif isinstance(record, Header):
                scan.header = record
        position = end
        scan.end_offset = end
        if opcode == Opcode.DATA_END:
            scan.complete = True
            break
    return scan


def find_mcap(bag) -> Path:
    """
    Return the MCAP file of a bag folder (or the file itself when given one).

    The file named by metadata.yaml when it exists there, else the folder's only ``.mcap``.
    """
    bag = Path(bag)
    if bag.is_file():
        return bag
    if not bag.is_dir():
        raise BagError(f'no bag at {bag}')
    metadata_file = bag / 'metadata.yaml'
    if metadata_file.is_file():
        try:
            info = yaml.safe_load(metadata_file.read_text(encoding='utf-8'))
            paths = info['rosbag2_bagfile_information']['relative_file_paths']
        except (yaml.YAMLError, KeyError, TypeError):
            paths = []
        for relative in paths:
            if (bag / relative).is_file():
                return bag / relative
    candidates = sorted(bag.glob('*.mcap'))
    if len(candidates) == 1:
        return candidates[0]
    if not candidates:
        raise BagError(f'bag {bag} holds no .mcap file')
    raise BagError(f'bag {bag} holds several .mcap files: '
                   + ', '.join(c.name for c in candidates))


def _has_footer(path: Path) -> bool:
    size = path.stat().st_size
    if size < len(_MAGIC) * 2 + _FOOTER_RECORD_SIZE:
        return False
    with open(path, 'rb') as stream:
        stream.seek(size - len(_MAGIC) - _FOOTER_RECORD_SIZE)
        tail = stream.read()
    return tail[0] == Opcode.FOOTER and tail[-len(_MAGIC):] == _MAGIC


def _summary(stream):
    """Return (SeekingReader, Summary) of a finished file, or None."""
    try:
        reader = SeekingReader(stream, validate_crcs=True)
        summary = reader.get_summary()
    except _DAMAGE:
        return None
    if summary is None or summary.statistics is None:
        return None
    return reader, summary


def read_metadata(bag) -> dict:
    """Return the ``rosbag2_bagfile_information`` mapping of a bag's metadata.yaml."""
    path = Path(bag) / 'metadata.yaml'
    try:
        document = yaml.safe_load(path.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise BagError(f'{path} does not exist (run `pendulum3d bag reindex {bag}`)') from None
    except yaml.YAMLError as error:
        raise BagError(f'{path} is not valid YAML: {error}') from None
    try:
        return document['rosbag2_bagfile_information']
    except (KeyError, TypeError):
        raise BagError(f'{path} has no rosbag2_bagfile_information') from None


def read_messages(bag, topics=None):
    """
    Iterate over a bag's messages as `BagMessage` (topic, type, log_time, publish_time, data).

    In log time order from the index of a finished bag; in file order, up to the last complete
    chunk, from a bag whose recording was killed.

    :param bag: the bag folder (or its .mcap file).
    :param topics: topic names to keep; default all.
    """
    path = find_mcap(bag)
    wanted = None if topics is None else set(topics)
    if _has_footer(path):
        with open(path, 'rb') as stream:
            found = _summary(stream)
            if found is not None:
                reader, summary = found
                types = {sid: s.name for sid, s in summary.schemas.items()}
                messages = reader.iter_messages(
                    topics=None if wanted is None else sorted(wanted), log_time_order=True)
                try:
                    for _, channel, message in messages:
                        yield BagMessage(channel.topic, types.get(channel.schema_id, ''),
                                         message.log_time, message.publish_time,
                                         message.data)
                except _DAMAGE as error:
                    raise BagError(
                        f'{path} is damaged ({error}); `pendulum3d bag reindex '
                        f'{path.parent}` keeps what is whole') from None
                return
    scan = _scan(path)
    types = {sid: s.name for sid, s in scan.schemas.items()}
    for message in scan.messages:
        channel = scan.channels.get(message.channel_id)
        if channel is None or (wanted is not None and channel.topic not in wanted):
            continue
        yield BagMessage(channel.topic, types.get(channel.schema_id, ''), message.log_time,
                         message.publish_time, message.data)


# --------------------------------------------------------------------------------------------
# Reindex


def _rosbag2_record(metadata_records) -> dict:
    for record in metadata_records:
        if record.name == 'rosbag2' and 'serialized_metadata' in record.metadata:
            try:
                document = yaml.safe_load(record.metadata['serialized_metadata'])
            except yaml.YAMLError:
                continue
            if isinstance(document, dict):
                return document
    return {}


def reindex(bag, chunk_size: int = DEFAULT_CHUNK_SIZE) -> dict:
    """
    Rebuild a bag's MCAP summary and metadata.yaml from what its file holds.

    The file is read up to its last complete record (a recording killed hard ends inside a
    chunk or before the summary); every message of every complete chunk is rewritten, with its
    times and sequence number, the schemas and channels as they were, the chunk compression as
    it was, into a new file that replaces the old one only once it is whole. Then the rosbag2
    metadata record and metadata.yaml are written. A finished bag goes through unchanged in
    content.

    :returns: the ``rosbag2_bagfile_information`` mapping written.
    """
    path = find_mcap(bag)
    bag_dir = path.parent
    scan = _scan(path)
    previous = _rosbag2_record(scan.metadata)
    compression = 'zstd' if 'zstd' in scan.compressions else 'none'
    temporary = path.with_name(path.name + '.reindex')
    custom = previous.get('custom_data') or {}
    with open(temporary, 'wb') as stream:
        out = _McapBag(stream, path.name, compression, chunk_size,
                       previous.get('ros_distro') or _ros_distro(), custom,
                       scan.header.library if scan.header is not None else _library())
        by_channel = {}
        for channel_id, channel in scan.channels.items():
            schema = scan.schemas.get(channel.schema_id)
            if schema is None:
                continue
            by_channel[channel_id] = out.add_topic(
                channel.topic, schema.name,
                channel.metadata.get('offered_qos_profiles', '[]'),
                channel.metadata.get('topic_type_hash', ''),
                schema=(schema.encoding, schema.data))
        for message in scan.messages:
            topic = by_channel.get(message.channel_id)
            if topic is not None:
                out.write(topic, message.data, message.log_time, message.publish_time,
                          message.sequence)
        metadata = out.finish()
    os.replace(temporary, path)
    _write_metadata_yaml(bag_dir, metadata)
    return metadata


# --------------------------------------------------------------------------------------------
# Info


def _format_size(size: int) -> str:
    units = ('B', 'KiB', 'MiB', 'GiB', 'TiB')
    value = float(size)
    index = 0
    while value >= 1024 and index < len(units) - 1:
        value /= 1024
        index += 1
    return f'{value:.0f} {units[index]}' if index == 0 else f'{value:.1f} {units[index]}'


def _format_seconds(nanoseconds: int) -> str:
    return f'{nanoseconds // 1_000_000_000}.{nanoseconds % 1_000_000_000:09d}'


def _format_time(nanoseconds: int) -> str:
    moment = datetime.datetime.fromtimestamp(nanoseconds // 1_000_000_000)
    return (f'{moment:%b} {moment.day:2d} {moment:%Y %H:%M:%S}.'
            f'{nanoseconds % 1_000_000_000:09d} ({_format_seconds(nanoseconds)})')


@dataclass
class TopicSummary:
    """What `summarize` tells of one topic."""

    name: str
    type_name: str
    message_count: int
    first_time: int
    last_time: int

    @property
    def rate(self):
        """Return messages per second of log time, None with fewer than two messages."""
        span = self.last_time - self.first_time
        if self.message_count < 2 or span <= 0:
            return None
        return (self.message_count - 1) * 1e9 / span


@dataclass
class BagSummary:
    """What `summarize` tells of a bag."""

    mcap_path: Path
    size: int
    complete: bool
    message_count: int
    start_time: int
    end_time: int
    compression: str
    ros_distro: str
    topics: list
    note: str = ''


def _index_times(stream, summary) -> dict:
    """Return channel id -> (first, last) log time from the message indexes."""
    times = {}
    for chunk_index in summary.chunk_indexes:
        for channel_id, offset in chunk_index.message_index_offsets.items():
            stream.seek(offset)
            prefix = stream.read(_RECORD_PREFIX)
            if len(prefix) < _RECORD_PREFIX or prefix[0] != Opcode.MESSAGE_INDEX:
                raise BagError(f'bad message index at byte {offset}')
            length = int.from_bytes(prefix[1:], 'little')
            index = MessageIndex.read(ReadDataStream(io.BytesIO(stream.read(length))))
            if not index.records:
                continue
            stamps = [entry[0] for entry in index.records]
            first, last = times.get(channel_id, (min(stamps), max(stamps)))
            times[channel_id] = (min(first, min(stamps)), max(last, max(stamps)))
    return times


def summarize(bag) -> BagSummary:
    """Return counts, times, types and compression of a bag, from its index when finished."""
    path = find_mcap(bag)
    size = path.stat().st_size
    distro = ''
    try:
        distro = str(read_metadata(path.parent).get('ros_distro', ''))
    except BagError:
        pass
    found = None
    if _has_footer(path):
        with open(path, 'rb') as stream:
            found = _summary(stream)
            if found is not None:
                reader, summary = found
                stats = summary.statistics
                times = _index_times(stream, summary)
                counts = stats.channel_message_counts
                topics = []
                for channel_id, channel in sorted(summary.channels.items()):
                    schema = summary.schemas.get(channel.schema_id)
                    first, last = times.get(channel_id, (0, 0))
                    topics.append(TopicSummary(channel.topic, schema.name if schema else '',
                                               counts.get(channel_id, 0), first, last))
                compressions = {c.compression for c in summary.chunk_indexes}
                if not distro:
                    records = list(reader.iter_metadata())
                    distro = str(_rosbag2_record(records).get('ros_distro', ''))
                return BagSummary(path, size, True, stats.message_count,
                                  stats.message_start_time if stats.message_count else 0,
                                  stats.message_end_time if stats.message_count else 0,
                                  _compression_label(compressions), distro, topics)
    scan = _scan(path)
    per_channel = {}
    for message in scan.messages:
        count, first, last = per_channel.get(message.channel_id,
                                             (0, message.log_time, message.log_time))
        per_channel[message.channel_id] = (count + 1, min(first, message.log_time),
                                           max(last, message.log_time))
    topics = []
    for channel_id, channel in sorted(scan.channels.items()):
        schema = scan.schemas.get(channel.schema_id)
        count, first, last = per_channel.get(channel_id, (0, 0, 0))
        topics.append(TopicSummary(channel.topic, schema.name if schema else '', count, first,
                                   last))
    starts = [t.first_time for t in topics if t.message_count]
    ends = [t.last_time for t in topics if t.message_count]
    note = (f'the file has no summary ({scan.stopped}); shown: its complete chunks. '
            f'Run `pendulum3d bag reindex {path.parent}` to finish it.')
    return BagSummary(path, size, False, len(scan.messages), min(starts, default=0),
                      max(ends, default=0), _compression_label(scan.compressions),
                      distro or str(_rosbag2_record(scan.metadata).get('ros_distro', '')),
                      topics, note)


def _compression_label(compressions) -> str:
    names = sorted(c for c in compressions if c)
    return ', '.join(names) + ' (MCAP chunks)' if names else 'none'


def info(bag) -> str:
    """Return a ``ros2 bag info``-like description: files, size, times, topics, rates."""
    summary = summarize(bag)
    duration = summary.end_time - summary.start_time
    lines = [
        f'Files:             {summary.mcap_path.name}',
        f'Bag size:          {_format_size(summary.size)}',
        f'Storage id:        {STORAGE_ID}',
        f'ROS Distro:        {summary.ros_distro or "unknown"}',
        f'Duration:          {_format_seconds(duration)}s',
        f'Start:             {_format_time(summary.start_time)}',
        f'End:               {_format_time(summary.end_time)}',
        f'Messages:          {summary.message_count}',
        f'Compression:       {summary.compression}',
    ]
    if not summary.topics:
        lines.append('Topic information: ')
    width_name = max((len(t.name) for t in summary.topics), default=0)
    width_type = max((len(t.type_name) for t in summary.topics), default=0)
    width_count = max((len(str(t.message_count)) for t in summary.topics), default=0)
    for number, topic in enumerate(summary.topics):
        rate = 'n/a' if topic.rate is None else f'{topic.rate:.3f} Hz'
        label = 'Topic information: ' if number == 0 else ' ' * 19
        lines.append(
            f'{label}Topic: {topic.name:<{width_name}} | Type: {topic.type_name:<{width_type}} | '
            f'Count: {topic.message_count:>{width_count}} | Rate: {rate} | '
            f'Serialization Format: {SERIALIZATION_FORMAT}')
    if summary.note:
        lines.append(f'Note:              {summary.note}')
    return '\n'.join(lines) + '\n'


# --------------------------------------------------------------------------------------------
# Decoding and export


@functools.lru_cache(maxsize=None)
def message_class(type_name: str):
    """Return the installed Python message class of ``pkg/msg/Type``."""
    package, namespace, name = _split_type_name(type_name)
    try:
        module = importlib.import_module(f'{package}.{namespace}')
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(f'message type {type_name} is not installed') from None


def decode(type_name: str, data: bytes):
    """Deserialize CDR bytes into the installed rclpy message class (no rclpy.init, no DDS)."""
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, message_class(type_name))


def _field_names(value):
    kind = type(value)
    if hasattr(kind, 'get_fields_and_field_types'):
        return list(kind.get_fields_and_field_types())
    if is_dataclass(value) and not isinstance(value, type):
        return [f.name for f in dataclass_fields(value) if not f.name.startswith('__')]
    if isinstance(value, dict):
        return list(value)
    slots = getattr(kind, '__slots__', None)
    if slots and not isinstance(value, (str, bytes, int, float, bool)):
        return [slots] if isinstance(slots, str) else list(slots)
    return None


def _flatten_into(out: dict, key: str, value) -> None:
    names = _field_names(value)
    if names is not None:
        getter = value.get if isinstance(value, dict) else functools.partial(getattr, value)
        for name in names:
            _flatten_into(out, f'{key}.{name}' if key else name, getter(name))
        return
    if isinstance(value, (bytes, bytearray)) and len(value) == 1:
        out[key] = value[0]
        return
    if isinstance(value, (bytes, bytearray, list, tuple)) or (
            hasattr(value, 'tolist') and not isinstance(value, (int, float, bool))):
        items = value.tolist() if hasattr(value, 'tolist') else value
        if not isinstance(items, (list, tuple, bytes, bytearray)):
            out[key] = items  # a numpy scalar
            return
        for index, item in enumerate(items):
            _flatten_into(out, f'{key}.{index}' if key else str(index), item)
        return
    out[key] = value


def flatten(msg, prefix: str = '') -> dict:
    """
    Return a message as a flat mapping of column name -> value.

    Nested fields are joined with dots and array elements by their index:
    ``header.stamp.sec``, ``vector.x``, ``pose.pose.orientation.w``,
    ``points.0.transforms.0.rotation.x``. Works on rclpy messages, on ``mcap_ros2`` and
    ``rosbags`` decoded messages and on plain mappings; values are Python scalars and strings.

    :param prefix: prepended (with a dot) to every name.
    """
    out = {}
    _flatten_into(out, prefix, msg)
    return out


def _csv_name(topic: str) -> str:
    return (topic.strip('/').replace('/', '.') or 'root') + '.csv'


def export_csv(bag, out_dir) -> list:
    """
    Write one CSV per topic into ``out_dir``: columns log_time_ns, publish_time_ns, fields.

    The file of topic ``/a/b`` is ``a.b.csv``; field columns are `flatten` names, in order of
    first appearance (a message without a column leaves it empty).

    :returns: the CSV paths written, sorted.
    """
    import csv

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = {}
    columns = {}
    for message in read_messages(bag):
        flat = flatten(decode(message.type_name, message.data))
        rows.setdefault(message.topic, []).append(
            (message.log_time, message.publish_time, flat))
        known = columns.setdefault(message.topic, {})
        for name in flat:
            known.setdefault(name, None)
    written = []
    for topic, topic_rows in rows.items():
        path = out_dir / _csv_name(topic)
        names = list(columns[topic])
        with open(path, 'w', newline='', encoding='utf-8') as stream:
            writer = csv.writer(stream)
            writer.writerow(['log_time_ns', 'publish_time_ns'] + names)
            for log_time, publish_time, flat in topic_rows:
                writer.writerow([log_time, publish_time] + [flat.get(n, '') for n in names])
        written.append(path)
    return sorted(written)
