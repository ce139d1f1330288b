"""
Converting a bag into another, for what ``ros2 bag convert`` is used for.

Keep or drop topics, cut a log-time window, merge a split bag into one file or split one
(``max_bag_size``, ``max_bag_duration``), change the chunk compression. Built on the floor's
reader (`read_messages`: every file of the input as one bag, in log-time order, in memory
bounded by a chunk) and writer (`BagWriter`: a rosbag2-layout bag with metadata.yaml); the
messages are copied as they are stored (CDR bytes, log and publish time), each topic with the
type, schema, offered QoS (in metadata version 9 form: `normalize_qos_profile`) and type hash
the input gives it. The run description (``custom_data``) and ``ros_distro`` go over too.
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Optional, Sequence

from pendulum3d_ros.bag.info import summarize
from pendulum3d_ros.bag.metadata import dump_qos_profiles
from pendulum3d_ros.bag.reader import bag_folder, open_files, read_messages
from pendulum3d_ros.bag.reindex import _previous_description
from pendulum3d_ros.bag.topic_info import bag_topics
from pendulum3d_ros.bag.writer import BagWriter, check_compression, DEFAULT_CHUNK_SIZE
from pendulum3d_ros.core.exceptions import BagError

_NS = 1_000_000_000


@dataclass
class Window:
    """A log-time window [start, end] of a bag, ns since the epoch (both ends kept)."""

    start: int
    end: int


def full_name(topic: str) -> str:
    """Return a topic name as a node in the root namespace resolves it (``AAA`` -> ``/AAA``)."""
    return topic if topic.startswith('/') else '/' + topic


def select_topics(available, topics=None, exclude=None, bag='the bag') -> list:
    """
    Return the names of ``available`` that ``topics`` keeps and ``exclude`` does not drop.

    Names compare as a root node resolves them, so ``AAA`` and ``/AAA`` are one topic.

    :raises BagError: naming each topic asked for or excluded that the bag does not hold.
    """
    by_full = {full_name(name): name for name in available}
    named = list(topics or ()) + list(exclude or ())
    missing = [name for name in named if full_name(name) not in by_full]
    if missing:
        raise BagError(f'{bag} holds no topic {", ".join(missing)}; its topics: '
                       f'{", ".join(sorted(available)) or "none"}')
    keep = {full_name(name) for name in topics} if topics else set(by_full)
    drop = {full_name(name) for name in exclude or ()}
    return [name for name in available if full_name(name) in keep - drop]


def window(bag, start: Optional[float] = None, end: Optional[float] = None,
           names=('the window start', 'the window end')) -> Window:
    """
    Return the window of a bag from ``start`` to ``end`` seconds after its first message.

    :param names: what ``start`` and ``end`` are called in an error (the options).
    :raises BagError: when ``start`` is negative or past the bag's last message, or ``end``
        comes before ``start``; the message gives the bag's duration.
    """
    summary = summarize(bag)
    first, last = summary.start_time, summary.end_time
    duration = (last - first) / _NS
    for value, name in ((start, names[0]), (end, names[1])):
        if value is not None and not (value >= 0 and math.isfinite(value)):
            raise BagError(f'{name} {value} s is negative or not finite (it counts from the '
                           "bag's first message)")
    if start is not None and first + round(start * _NS) > last:
        raise BagError(f'{names[0]} {start:g} s is past the end of {bag}, whose messages '
                       f'span {duration:.9g} s')
    if end is not None and start is not None and end < start:
        raise BagError(f'{names[1]} {end:g} s comes before {names[0]} {start:g} s')
    return Window(first + round((start or 0.0) * _NS),
                  last if end is None else min(last, first + round(end * _NS)))


def _input_compression(files) -> str:
    # lz4 (which BagWriter does not write) and mixed inputs come out as zstd, as reindex does.
    compressions = set().union(*(f.compressions for f in files)) - {''}
    return 'zstd' if compressions else 'none'


def convert_bag(source, target, *, topics: Optional[Sequence[str]] = None,
                exclude_topics: Optional[Sequence[str]] = None,
                start: Optional[float] = None, end: Optional[float] = None,
                compression: Optional[str] = None, max_bag_size: int = 0,
                max_bag_duration: float = 0.0, chunk_size: int = DEFAULT_CHUNK_SIZE) -> dict:
    """
    Write the messages of bag ``source`` that are asked for into a new bag ``target``.

    :param topics: topics to keep (default all); ``exclude_topics``: topics to drop.
    :param start: seconds after the input's first message where the window starts (kept).
    :param end: seconds after the input's first message where the window ends (kept).
    :param compression: ``none`` or ``zstd``; default the input's (zstd if any file of it
        has compressed chunks).
    :param max_bag_size: bytes after which the output is split (0: one file, merging a split
        input); ``max_bag_duration``: seconds of log time, likewise.
    :returns: the ``rosbag2_bagfile_information`` mapping of the output's metadata.yaml.
    :raises BagError: naming what was wrong: a missing input, an output that exists, a topic
        the input does not hold, a window outside it, a compression not offered.
    """
    if compression is not None:
        check_compression(compression)      # before the input is read
    files = open_files(source)
    described = bag_topics(source)
    kept = select_topics(list(described), topics, exclude_topics, f'bag {source}')
    span = window(source, start, end)
    target = Path(target)
    if target.resolve() == bag_folder(source).resolve():
        raise BagError(f'the output {target} is the input bag; choose another folder')
    previous = _previous_description(bag_folder(source), files)
    if max_bag_size:
        # A file is split once its written chunks reach max_bag_size: chunks no larger, so
        # that a file holds about max_bag_size bytes, not a whole default chunk (768 KiB).
        chunk_size = min(chunk_size, max_bag_size)
    writer = BagWriter(target, compression=compression or _input_compression(files),
                       chunk_size=chunk_size, flush_period=None,
                       ros_distro=previous.get('ros_distro') or None,
                       custom_data=previous.get('custom_data') or None,
                       max_bag_size=max_bag_size, max_bag_duration=max_bag_duration)
    with writer:
        for name in kept:
            topic = described[name]
            writer.add_topic(name, topic.type_name,
                             dump_qos_profiles(topic.offered_qos_profiles), topic.type_hash,
                             schema=topic.schema)
        write = writer.write
        for message in read_messages(source, topics=kept):
            if message.log_time > span.end:
                break                    # log-time order: nothing later is in the window
            if message.log_time >= span.start:
                write(message.topic, message.data, message.log_time, message.publish_time)
    return writer.close()
