"""
The ros2msg schema texts and RIHS01 type hashes the bag writer stores, against independent truth.

The schema text is rebuilt here by hand from the installed ``.msg`` files (``share/<pkg>/msg/``
under AMENT_PREFIX_PATH), in the order rosbag2_storage_mcap's
``MessageDefinitionCache::get_full_text`` (message_definition_cache.cpp) gives: the type's own
file, then, for each dependency not yet written, in the sorted order of the ``std::set`` of
field types and depth first, a newline, a line of 80 ``=``, ``MSG: pkg/Type`` (the field type
as spelled in the ``.msg`` file, the package prepended when it is unqualified) and that
dependency's own file. The order is written out below, type by type, rather than derived.

The type hash is computed a second way, by rosbags' ``Typestore.hash_rihs01`` (REP-2011) over
the types parsed from the same ``.msg`` files, and compared with `installed_type_hash`, which
reads the hash the message packages install in ``share/<pkg>/msg/<Type>.json``.
"""

import os
from pathlib import Path
import sys

from mcap.reader import make_reader
from pendulum3d_ros.bag import BagWriter
from pendulum3d_ros.bag.schema import installed_type_hash
from pendulum3d_ros.bag.schema import message_definition
from pendulum3d_ros.bag.schema import schema_for
import pytest
from rosbags.typesys import get_types_from_msg
from rosbags.typesys import get_typestore
from rosbags.typesys import Stores

# Each type's dependencies in the order rosbag2 writes them, as derived by hand from the .msg
# files (sorted = std::set order, depth first, each once):
#   Vector3Stamped: {geometry_msgs/Vector3, std_msgs/Header}; Header -> builtin_interfaces/Time.
#   WrenchStamped: {geometry_msgs/Wrench, std_msgs/Header}; Wrench -> geometry_msgs/Vector3
#     (twice, written once); Header -> builtin_interfaces/Time.
#   Odometry: {geometry_msgs/PoseWithCovariance, geometry_msgs/TwistWithCovariance,
#     std_msgs/Header}; PoseWithCovariance -> Pose -> {Point, Quaternion};
#     TwistWithCovariance -> Twist -> Vector3 (linear and angular, written once);
#     Header -> builtin_interfaces/Time.
DEPENDENCY_ORDER = {
    'geometry_msgs/msg/Vector3Stamped': [
        'geometry_msgs/Vector3',
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ],
    'geometry_msgs/msg/WrenchStamped': [
        'geometry_msgs/Wrench',
        'geometry_msgs/Vector3',
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ],
    'nav_msgs/msg/Odometry': [
        'geometry_msgs/PoseWithCovariance',
        'geometry_msgs/Pose',
        'geometry_msgs/Point',
        'geometry_msgs/Quaternion',
        'geometry_msgs/TwistWithCovariance',
        'geometry_msgs/Twist',
        'geometry_msgs/Vector3',
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ],
}
TYPES = sorted(DEPENDENCY_ORDER)


def _prefixes():
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    return prefixes + [sys.prefix]     # the pip path's wheels install share/ under sys.prefix


def msg_file(type_name: str) -> str:
    """Return the installed .msg text of ``pkg/Type`` or ``pkg/msg/Type``, byte for byte."""
    parts = type_name.split('/')
    package, name = parts[0], parts[-1]
    for prefix in _prefixes():
        path = Path(prefix) / 'share' / package / 'msg' / f'{name}.msg'
        if path.is_file():
            return path.read_bytes().decode('utf-8')     # no newline translation
    pytest.fail(f'no share/{package}/msg/{name}.msg under {_prefixes()}')


def expected_text(type_name: str) -> str:
    """Return the schema text of ``type_name`` as rosbag2 writes it, from DEPENDENCY_ORDER."""
    text = msg_file(type_name)
    for dependency in DEPENDENCY_ORDER[type_name]:
        text += '\n' + '=' * 80 + '\n' + f'MSG: {dependency}\n' + msg_file(dependency)
    return text


def rosbags_hash(type_name: str) -> str:
    """Return the RIHS01 hash rosbags computes from the .msg files of the type and its deps."""
    store = get_typestore(Stores.EMPTY)
    types = {}
    for name in [type_name] + DEPENDENCY_ORDER[type_name]:
        package, short = name.split('/')[0], name.split('/')[-1]
        types.update(get_types_from_msg(msg_file(name), f'{package}/msg/{short}'))
    store.register(types)
    return store.hash_rihs01(type_name)


@pytest.mark.parametrize('type_name', TYPES)
def test_schema_text_is_the_hand_built_text(type_name):
    expected = expected_text(type_name)
    assert message_definition(type_name) == expected
    assert schema_for(type_name) == ('ros2msg', expected)


def test_hand_built_text_spot_checks():
    text = expected_text('nav_msgs/msg/Odometry')
    headers = [line for line in text.split('\n') if line.startswith('MSG: ')]
    assert headers == [f'MSG: {name}' for name in DEPENDENCY_ORDER['nav_msgs/msg/Odometry']]
    assert text.count('=' * 80 + '\n') == 9
    assert text.startswith(msg_file('nav_msgs/msg/Odometry'))
    assert text.endswith(msg_file('builtin_interfaces/Time'))


@pytest.mark.parametrize('type_name', TYPES)
def test_installed_type_hash_matches_rosbags(type_name):
    expected = rosbags_hash(type_name)
    assert expected.startswith('RIHS01_') and len(expected) == len('RIHS01_') + 64
    assert installed_type_hash(type_name) == expected


def test_bag_writer_stores_the_hand_built_text_and_hash(tmp_path):
    topics = {f'/t{i}': type_name for i, type_name in enumerate(TYPES)}
    with BagWriter(tmp_path / 'bag') as writer:
        for topic, type_name in topics.items():
            writer.add_topic(topic, type_name, '', '')      # '': the installed hash
        mcap_path = writer.files[0]
    with open(mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    schemas = {schema.id: schema for schema in summary.schemas.values()}
    assert len(schemas) == len(TYPES)
    for channel in summary.channels.values():
        type_name = topics[channel.topic]
        schema = schemas[channel.schema_id]
        assert schema.name == type_name
        assert schema.encoding == 'ros2msg'
        assert schema.data.decode('utf-8') == expected_text(type_name)
        assert channel.metadata['topic_type_hash'] == rosbags_hash(type_name)
