"""Message definitions as rosbag2 stores them: ros2msg schema text, type hashes, stamps."""

import functools
import json
from pathlib import Path
import re
import sys

from ament_index_python.packages import get_package_share_directory
from ament_index_python.packages import PackageNotFoundError
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.plumbing import cdr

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


def split_type_name(type_name: str):
    match = _PACKAGE_TYPENAME.match(type_name)
    if match is None:
        raise BagError(f'type name {type_name!r} is not of the form pkg/msg/Type')
    return match.group(1), (match.group(2) or 'msg/').rstrip('/'), match.group(3)


@functools.lru_cache(maxsize=None)
def _definition_file(type_name: str, extension: str) -> str:
    package, namespace, name = split_type_name(type_name)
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
            dependencies = _msg_dependencies(text, split_type_name(type_name)[0])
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
        package, namespace, name = split_type_name(type_name)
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
            package = split_type_name(current)[0]
            text = _definition_file(current, '.msg')
        except BagError:
            return False
        first = _first_field_type(text, package)
        if first is None or first in _PRIMITIVE_TYPES:
            return False
        if split_type_name(first)[0::2] == tuple(_STAMP_TYPE.split('/')):
            return True
        current = first
    return False


def leading_stamp_ns(data: bytes) -> int:
    """
    Return, in ns, the stamp a CDR message begins with (see `has_leading_stamp`).

    Read by `pendulum3d_ros.plumbing.cdr.leading_stamp`. A stamp before the epoch reads as 0,
    since MCAP times are unsigned; BagError for too few bytes.
    """
    try:
        sec, nanosec = cdr.leading_stamp(data)
    except ValueError as error:
        raise BagError(str(error)) from None
    return max(0, cdr.stamp_ns(sec, nanosec))
