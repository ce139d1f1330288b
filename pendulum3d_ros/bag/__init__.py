"""
Recording to and reading from rosbag2-layout MCAP bags, without ROS (no rclpy).

A bag is a folder ``NAME/`` holding ``metadata.yaml`` and ``NAME_0.mcap`` (``NAME_1.mcap`` ...
when split by size or duration), laid out as ``ros2 bag record -s mcap`` (rosbag2 Jazzy,
rosbag2_storage_mcap) lays it out:

- MCAP header profile ``ros2``; one schema per message type, encoding ``ros2msg``, whose text
  is built as rosbag2_storage_mcap's ``MessageDefinitionCache::get_full_text`` builds it: the
  type's ``.msg`` file, then each dependency once, depth first in sorted order, each after a
  newline, a line of 80 ``=`` and ``MSG: pkg/Type`` (`schema`);
- channels with message encoding ``cdr`` and the metadata ``offered_qos_profiles`` (YAML, as
  rosbag2's ``serialize_rclcpp_qos_vector`` writes it for metadata version 9: policies as
  lower-case names, durations as ``sec``/``nsec``) and ``topic_type_hash`` (``RIHS01_<hex>``)
  (`metadata`);
- log time = receive time, publish time = the message's stamp;
- chunked (zstd or uncompressed), with message indexes, chunk indexes, statistics and summary;
- a metadata record named ``rosbag2`` whose ``serialized_metadata`` is the bag metadata YAML;
- ``metadata.yaml`` version 9 with the keys rosbag2 writes under
  ``rosbag2_bagfile_information``.

`BagWriter` (`writer`) writes a bag, splits it like rosbag2 (``max_bag_size``,
``max_bag_duration``) and refuses to overwrite one. A chunk is closed at least every flush
period, so a process killed hard loses at most that much; `reindex` rebuilds the summaries and
``metadata.yaml`` of such a bag from its complete chunks. `read_messages` (`reader`), `info`
(`info`), `export_csv`, `decode_message` and `flatten` (`export`) read any rosbag2 MCAP bag,
split or not, as one bag in log time order, in memory bounded by a chunk; messages are decoded
by mcap_ros2 from the ros2msg schema text the file stores, so types not installed here read
too. `convert_bag` (`convert`) copies a bag into a new one as ``ros2 bag convert`` does:
topics kept or dropped, a log-time window, merged or split, compression changed;
`bag_topics` (`topics`) tells each topic's type, schema, offered QoS and count, for it and
for the player (`pendulum3d_ros.ros.player`).
"""

from pendulum3d_ros.bag.convert import convert_bag, select_topics
from pendulum3d_ros.bag.export import decode, decode_message, export_csv, flatten
from pendulum3d_ros.bag.info import BagSummary, info, summarize, TopicSummary
from pendulum3d_ros.bag.metadata import (dump_qos_profiles, INFINITE_DURATION_NS,
                                         load_qos_profiles, METADATA_VERSION,
                                         normalize_qos_profile, qos_profile_dict, read_metadata,
                                         SERIALIZATION_FORMAT, STORAGE_ID)
from pendulum3d_ros.bag.reader import (bag_files, bag_folder, BagMessage, BagSchema, find_mcap,
                                       McapFile, open_files, read_messages)
from pendulum3d_ros.bag.reindex import reindex
from pendulum3d_ros.bag.schema import (has_leading_stamp, installed_type_hash,
                                       leading_stamp_ns, message_definition, schema_for,
                                       share_directory)
from pendulum3d_ros.bag.topic_info import bag_topics, BagTopic
from pendulum3d_ros.bag.writer import (BagWriter, COMPRESSIONS, DEFAULT_CHUNK_SIZE,
                                       DEFAULT_FLUSH_PERIOD)

__all__ = [
    'bag_files', 'bag_folder', 'bag_topics', 'BagMessage', 'BagSchema', 'BagSummary',
    'BagTopic', 'BagWriter', 'COMPRESSIONS', 'convert_bag', 'DEFAULT_CHUNK_SIZE',
    'DEFAULT_FLUSH_PERIOD', 'decode', 'decode_message',
    'dump_qos_profiles', 'export_csv', 'find_mcap', 'McapFile', 'open_files',
    'flatten', 'has_leading_stamp', 'INFINITE_DURATION_NS', 'info', 'installed_type_hash',
    'leading_stamp_ns', 'load_qos_profiles', 'message_definition', 'METADATA_VERSION',
    'normalize_qos_profile', 'qos_profile_dict', 'read_messages', 'read_metadata', 'reindex',
    'schema_for', 'select_topics',
    'SERIALIZATION_FORMAT', 'share_directory', 'STORAGE_ID', 'summarize', 'TopicSummary',
]
