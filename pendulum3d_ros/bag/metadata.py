"""
The rosbag2 metadata: offered QoS profiles as YAML, metadata.yaml (version 9).

Hand-written, with PyYAML: no Python library writes rosbag2's YAML in rosbag2's layout.
"""

import os
from pathlib import Path

from pendulum3d_ros.core.exceptions import BagError
import yaml

#: Storage identifier written to metadata.yaml, as rosbag2_storage_mcap names itself.
STORAGE_ID = 'mcap'
#: The metadata.yaml version rosbag2 Jazzy writes.
METADATA_VERSION = 9
#: Message encoding of every channel.
SERIALIZATION_FORMAT = 'cdr'
#: RMW_DURATION_INFINITE as rosbag2 writes it.
INFINITE_DURATION_NS = 2 ** 63 - 1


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


# The rmw policy enums by value (rmw/types.h, Jazzy), as bags before metadata version 9 wrote
# them (``history: 3``), and their names, as version 9 writes them.
_POLICY_NAMES = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown',
                   'best_available'),
    'liveliness': ('system_default', 'automatic', 'manual_by_node', 'manual_by_topic',
                   'unknown', 'best_available'),
}
_DEFAULT_POLICIES = {'history': 'keep_last', 'reliability': 'reliable',
                     'durability': 'volatile', 'liveliness': 'automatic'}
# RMW_DURATION_INFINITE as rosbag2 before Humble wrote it (a 32-bit sec and nsec).
_OLD_INFINITE = (2 ** 31 - 1, 2 ** 32 - 1)


def _policy(profile: dict, key: str) -> str:
    value = profile.get(key, _DEFAULT_POLICIES[key])
    names = _POLICY_NAMES[key]
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise BagError(f'offered QoS {key} {value!r} is neither a policy name nor a number')
    if isinstance(value, int):
        if not 0 <= value < len(names):
            raise BagError(f'offered QoS {key} {value} is not one of the rmw values 0-'
                           f'{len(names) - 1}')
        return names[value]
    name = value.strip().lower()
    if name not in names:
        raise BagError(f'offered QoS {key} {value!r} is not one of {", ".join(names)}')
    return name


def _duration_ns(profile: dict, key: str) -> int:
    value = profile.get(key)
    if value is None:
        return INFINITE_DURATION_NS
    try:
        sec, nsec = int(value.get('sec', 0)), int(value.get('nsec', 0))
    except (AttributeError, TypeError, ValueError):
        raise BagError(f'offered QoS {key} {value!r} is not a {{sec, nsec}} mapping') from None
    if (sec, nsec) == _OLD_INFINITE or sec * 1_000_000_000 + nsec >= INFINITE_DURATION_NS:
        return INFINITE_DURATION_NS
    return sec * 1_000_000_000 + nsec


def normalize_qos_profile(profile) -> dict:
    """
    Return an offered QoS profile of any metadata version in the version 9 form.

    Bags before version 9 (rosbag2 before Jazzy, and the bags of other writers that copy
    them) give the policies as the rmw enum numbers and an infinite duration as
    2147483647 s 4294967295 ns; version 9 gives names and 9223372036 s 854775807 ns
    (`qos_profile_dict`). A missing key takes rclcpp's default.

    :raises BagError: naming the key, for a value that is neither.
    """
    if not isinstance(profile, dict):
        raise BagError(f'an offered QoS profile must be a mapping, not {profile!r}')
    try:
        depth = int(profile.get('depth', 10))
    except (TypeError, ValueError):
        raise BagError(f'offered QoS depth {profile.get("depth")!r} is not a number') from None
    return qos_profile_dict(
        history=_policy(profile, 'history'), depth=depth,
        reliability=_policy(profile, 'reliability'),
        durability=_policy(profile, 'durability'),
        deadline_ns=_duration_ns(profile, 'deadline'),
        lifespan_ns=_duration_ns(profile, 'lifespan'),
        liveliness=_policy(profile, 'liveliness'),
        liveliness_lease_duration_ns=_duration_ns(profile, 'liveliness_lease_duration'),
        avoid_ros_namespace_conventions=bool(
            profile.get('avoid_ros_namespace_conventions', False)))


class _Dumper(yaml.SafeDumper):
    """YAML in yaml-cpp's layout: sequences indented under their key, null as ``~``."""

    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)


_Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar('tag:yaml.org,2002:null', '~'))


def _dump_yaml(data) -> str:
    return yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True)


class FileEntry:
    """One file of a bag as metadata.yaml lists it: name, message count, first and last time."""

    __slots__ = ('path', 'message_count', 'start', 'end')

    def __init__(self, path: str, message_count: int = 0, start: int = 0, end: int = 0):
        self.path, self.message_count, self.start, self.end = path, message_count, start, end

    def add(self, log_time: int) -> None:
        """Count one message logged at ``log_time``."""
        if self.message_count == 0:
            self.start = self.end = log_time
        else:
            self.start = min(self.start, log_time)
            self.end = max(self.end, log_time)
        self.message_count += 1


def _bag_metadata(topics, files, ros_distro, custom_data) -> dict:
    """
    Return the ``rosbag2_bagfile_information`` mapping, keys in rosbag2's order.

    :param topics: objects with name, type_name, offered_qos_profiles, type_hash and
        message_count (over every file).
    :param files: `FileEntry` of each file, in order.
    """
    files = list(files)
    counted = [f for f in files if f.message_count]
    message_count = sum(f.message_count for f in files)
    start = min((f.start for f in counted), default=0)
    end = max((f.end for f in counted), default=0)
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
        'relative_file_paths': [f.path for f in files],
        'files': [{
            'path': f.path,
            'starting_time': {'nanoseconds_since_epoch': f.start if f.message_count else 0},
            'duration': {'nanoseconds': f.end - f.start if f.message_count else 0},
            'message_count': f.message_count,
        } for f in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ros_distro,
    }


def _write_metadata_yaml(bag_dir: Path, metadata: dict) -> None:
    target = bag_dir / 'metadata.yaml'
    temporary = bag_dir / '.metadata.yaml.tmp'
    temporary.write_text(_dump_yaml({'rosbag2_bagfile_information': metadata}),
                         encoding='utf-8')
    os.replace(temporary, target)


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
