"""
What a bag tells of each of its topics: type, schema, offered QoS, type hash, message count.

For the player (a publisher per topic, with the recorded type and QoS) and the converter (a
channel per topic, as the input had it). Read from the files' channels (their metadata holds
``offered_qos_profiles`` and ``topic_type_hash``, as rosbag2_storage_mcap writes them) and
schemas, counted from the files' statistics; metadata.yaml adds topics without a message
and what a channel leaves out. A file without summary (a recording killed hard) is read
through once to find its channels and counts.
"""

from dataclasses import dataclass
from dataclasses import field as dataclass_field
from typing import Dict, Optional

from pendulum3d_ros.bag.metadata import load_qos_profiles, normalize_qos_profile
from pendulum3d_ros.bag.metadata import read_metadata
from pendulum3d_ros.bag.reader import bag_folder, open_files
from pendulum3d_ros.core.exceptions import BagError


@dataclass
class BagTopic:
    """One topic of a bag."""

    name: str
    type_name: str
    #: the publishers' offered QoS profiles, each in metadata version 9 form
    offered_qos_profiles: list = dataclass_field(default_factory=list)
    type_hash: str = ''
    #: (encoding, text bytes) of the schema the file stores, None without one
    schema: Optional[tuple] = None
    message_count: int = 0


def _profiles(value, topic: str) -> list:
    """Return offered QoS profiles (a YAML string or a list) in version 9 form."""
    if value is None or value == '':
        return []
    try:
        profiles = load_qos_profiles(value) if isinstance(value, str) else list(value)
        return [normalize_qos_profile(p) for p in profiles]
    except (BagError, TypeError) as error:
        raise BagError(f'topic {topic}: offered_qos_profiles unreadable ({error})') from None


def bag_topics(bag) -> Dict[str, BagTopic]:
    """
    Return topic name -> `BagTopic` of a bag (every file), in order of first appearance.

    :raises BagError: when the bag is missing, or gives a topic two types.
    """
    topics: Dict[str, BagTopic] = {}
    for found in open_files(bag):
        if found.complete:
            counts = dict(found.summary.statistics.channel_message_counts)
        else:
            counts = {}
            for raw in found.raw_messages(ordered=False):       # fills found.channels
                counts[raw.channel_id] = counts.get(raw.channel_id, 0) + 1
        for channel_id, channel in sorted(found.channels.items()):
            schema = found.schemas.get(channel.schema_id)
            type_name = schema.name if schema is not None else ''
            known = topics.get(channel.topic)
            if known is None:
                known = topics[channel.topic] = BagTopic(
                    channel.topic, type_name,
                    _profiles(channel.metadata.get('offered_qos_profiles'), channel.topic),
                    channel.metadata.get('topic_type_hash', ''),
                    (schema.encoding, bytes(schema.data)) if schema is not None else None)
            elif type_name and known.type_name and type_name != known.type_name:
                raise BagError(f'bag {bag}: topic {channel.topic} is {known.type_name} in one '
                               f'file and {type_name} in {found.path.name}')
            known.message_count += counts.get(channel_id, 0)
    _add_listed(bag, topics)
    return topics


def _add_listed(bag, topics: Dict[str, BagTopic]) -> None:
    """Add what metadata.yaml tells and the channels did not (topics without messages)."""
    try:
        listed = read_metadata(bag_folder(bag)).get('topics_with_message_count') or []
    except BagError:
        return                           # no metadata.yaml: the files tell everything
    for entry in listed:
        try:
            meta = entry['topic_metadata']
            name, type_name = str(meta['name']), str(meta.get('type') or '')
        except (KeyError, TypeError):
            continue
        known = topics.get(name)
        if known is None:
            topics[name] = BagTopic(name, type_name,
                                    _profiles(meta.get('offered_qos_profiles'), name),
                                    str(meta.get('type_description_hash') or ''))
            continue
        if not known.offered_qos_profiles:
            known.offered_qos_profiles = _profiles(meta.get('offered_qos_profiles'), name)
        if not known.type_hash:
            known.type_hash = str(meta.get('type_description_hash') or '')
