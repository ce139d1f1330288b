"""
Bags written by `pendulum3d_ros.bag` and read back, without DDS.

Messages of every type the product publishes are serialized with rclpy (no rclpy.init), written
with `BagWriter`, and decoded again by two independent readers, ``mcap_ros2`` (its own CDR
decoder, fed the schema text the bag holds) and ``rosbags`` (its rosbag2 reader, which reads
metadata.yaml, and its own type system built from the same schema text), each compared field by
field with what was written. The file layout (profile, schema encoding and text, channel
metadata, rosbag2 metadata record, chunk compression, metadata.yaml version 9) is checked
against what rosbag2_storage_mcap writes; files cut off as a hard kill leaves them are repaired
by `reindex`, which must keep every message of every complete chunk.
"""

import argparse
from pathlib import Path
import shutil

from helpers.bags import (assert_metadata_matches_file, LATCHED, load_metadata, make_message,
                          messages_of_complete_chunks, rosbags_messages, stamp_ns, STEP_NS, TOPICS,
                          VOLATILE, write_bag)
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.records import Message
from mcap.stream_reader import breakup_chunk
from mcap_ros2.reader import read_ros2_messages
from pendulum3d_ros import bag
from pendulum3d_ros.cli import bag as bag_cli
from pendulum3d_ros.core.exceptions import BagError
import pytest
from rclpy.serialization import serialize_message
from rosbags.typesys import get_types_from_msg


def assert_decoded_equal(bag_dir: Path, written) -> None:
    """Check both independent readers against what was written, message by message."""
    by_log_time = sorted(written, key=lambda entry: entry[3])
    mcap_path = bag.find_mcap(bag_dir)
    decoded = list(read_ros2_messages(str(mcap_path)))
    assert len(decoded) == len(written)
    for got, (topic, msg, _, log_time, publish_time) in zip(decoded, by_log_time):
        assert got.channel.topic == topic
        assert got.log_time_ns == log_time
        assert got.publish_time_ns == publish_time
        assert bag.flatten(got.ros_msg) == bag.flatten(msg)
    others, counts = rosbags_messages(bag_dir)
    assert len(others) == len(written)
    for (topic, got, log_time), (topic_w, msg, _, log_time_w, _) in zip(others, by_log_time):
        assert (topic, log_time) == (topic_w, log_time_w)
        assert bag.flatten(got) == bag.flatten(msg)
    expected_counts = {}
    for entry in written:
        expected_counts[entry[0]] = expected_counts.get(entry[0], 0) + 1
    assert {t: n for t, n in counts.items() if n} == expected_counts


# --------------------------------------------------------------------------------------------


def test_schema_text_is_rosbag2s_full_text():
    share = bag.share_directory('geometry_msgs').parent
    line = '\n' + '=' * 80 + '\n'
    expected = (
        (share / 'geometry_msgs/msg/Vector3Stamped.msg').read_text()
        + line + 'MSG: geometry_msgs/Vector3\n'
        + (share / 'geometry_msgs/msg/Vector3.msg').read_text()
        + line + 'MSG: std_msgs/Header\n'
        + (share / 'std_msgs/msg/Header.msg').read_text()
        + line + 'MSG: builtin_interfaces/Time\n'
        + (share / 'builtin_interfaces/msg/Time.msg').read_text())
    assert bag.message_definition('geometry_msgs/msg/Vector3Stamped') == expected
    assert bag.schema_for('geometry_msgs/msg/Vector3Stamped') == ('ros2msg', expected)


@pytest.mark.parametrize('type_name', sorted(set(TOPICS.values())))
def test_schema_text_holds_each_dependency_once(type_name):
    text = bag.message_definition(type_name)
    headers = [line for line in text.splitlines() if line.startswith('MSG: ')]
    assert len(headers) == len(set(headers))
    if type_name == 'nav_msgs/msg/Odometry':
        assert headers == [f'MSG: {t}' for t in (
            'geometry_msgs/PoseWithCovariance', 'geometry_msgs/Pose', 'geometry_msgs/Point',
            'geometry_msgs/Quaternion', 'geometry_msgs/TwistWithCovariance',
            'geometry_msgs/Twist', 'geometry_msgs/Vector3', 'std_msgs/Header',
            'builtin_interfaces/Time')]
    # rosbags parses it back into the full set of types.
    types = get_types_from_msg(text, type_name)
    assert type_name in types
    assert len(types) == len(headers) + 1


def test_unknown_type_has_no_definition():
    with pytest.raises(BagError, match='not installed'):
        bag.message_definition('no_such_pkg/msg/Nothing')
    with pytest.raises(BagError, match='no .msg definition'):
        bag.message_definition('std_msgs/msg/NoSuchType')
    assert bag.schema_for('no_such_pkg/msg/Nothing') == ('', '')


def test_qos_profiles_yaml_is_rosbag2s():
    text = bag.dump_qos_profiles([bag.qos_profile_dict(durability='transient_local', depth=1)])
    assert text == (
        '- history: keep_last\n'
        '  depth: 1\n'
        '  reliability: reliable\n'
        '  durability: transient_local\n'
        '  deadline:\n'
        '    sec: 9223372036\n'
        '    nsec: 854775807\n'
        '  lifespan:\n'
        '    sec: 9223372036\n'
        '    nsec: 854775807\n'
        '  liveliness: automatic\n'
        '  liveliness_lease_duration:\n'
        '    sec: 9223372036\n'
        '    nsec: 854775807\n'
        '  avoid_ros_namespace_conventions: false')
    assert bag.dump_qos_profiles([]) == '[]'
    assert bag.load_qos_profiles(text) == [
        bag.qos_profile_dict(durability='transient_local', depth=1)]
    with pytest.raises(BagError, match='sequence'):
        bag.load_qos_profiles('history: keep_last')


@pytest.mark.parametrize('type_name', sorted(set(TOPICS.values())))
def test_leading_stamp_read_without_decoding(type_name):
    topic = next(t for t, ty in TOPICS.items() if ty == type_name)
    msg = make_message(topic, 1234)
    stamped = type_name != 'std_msgs/msg/String'
    assert bag.has_leading_stamp(type_name) is stamped
    if stamped:
        assert bag.leading_stamp_ns(serialize_message(msg)) == stamp_ns(msg)


def test_leading_stamp_big_endian_and_negative():
    assert bag.leading_stamp_ns(b'\x00\x00\x00\x00' + bytes([0, 0, 0, 2, 0, 0, 0, 9])) == (
        2_000_000_009)
    data = bytearray(serialize_message(make_message('/x1', 0)))
    data[4:8] = (-1).to_bytes(4, 'little', signed=True)
    assert bag.leading_stamp_ns(bytes(data)) == 0


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_round_trip_decoded_by_mcap_ros2_and_rosbags(tmp_path, compression):
    bag_dir = tmp_path / 'run'
    written = write_bag(bag_dir, count=30, compression=compression, chunk_size=4096)
    assert sorted(p.name for p in bag_dir.iterdir()) == ['metadata.yaml', 'run_0.mcap']
    assert_decoded_equal(bag_dir, written)
    metadata = assert_metadata_matches_file(bag_dir)
    assert metadata['message_count'] == len(written)
    assert metadata['compression_format'] == metadata['compression_mode'] == ''
    assert metadata['custom_data'] is None
    assert metadata['ros_distro']
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in metadata['topics_with_message_count']}
    assert qos['/active_controller'] == [LATCHED]
    assert qos['/state'] == [VOLATILE]
    with open(bag_dir / 'run_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert len(summary.chunk_indexes) > 1
    expected = 'zstd' if compression == 'zstd' else ''
    assert {c.compression for c in summary.chunk_indexes} == {expected}
    assert all(c.message_index_length > 0 for c in summary.chunk_indexes)


def test_read_messages_gives_the_bytes_back(tmp_path):
    written = write_bag(tmp_path / 'run', count=5)
    got = list(bag.read_messages(tmp_path / 'run'))
    assert [(m.topic, m.type_name, m.log_time, m.publish_time, m.data) for m in got] == [
        (topic, TOPICS[topic], log_time, publish_time, data)
        for topic, _, data, log_time, publish_time in sorted(written, key=lambda e: e[3])]
    only = list(bag.read_messages(tmp_path / 'run', topics=['/x1']))
    assert [m.topic for m in only] == ['/x1'] * 5
    topic, type_name, *_ = only[0]
    assert (topic, type_name) == ('/x1', TOPICS['/x1'])


def test_existing_bag_is_never_overwritten(tmp_path):
    write_bag(tmp_path / 'run', count=2)
    before = {p.name: p.read_bytes() for p in (tmp_path / 'run').iterdir()}
    with pytest.raises(BagError, match='already exists; refusing to overwrite'):
        with bag.BagWriter(tmp_path / 'run') as writer:
            writer.add_topic('/x1', TOPICS['/x1'])
    assert {p.name: p.read_bytes() for p in (tmp_path / 'run').iterdir()} == before
    (tmp_path / 'file').write_text('keep me')
    with pytest.raises(BagError, match='refusing to overwrite'):
        bag.BagWriter(tmp_path / 'file').start()
    assert (tmp_path / 'file').read_text() == 'keep me'
    (tmp_path / 'empty').mkdir()
    with pytest.raises(BagError, match='refusing to overwrite'):
        bag.BagWriter(tmp_path / 'empty').start()


def test_writer_refuses_misuse(tmp_path):
    with pytest.raises(BagError, match='compression'):
        bag.BagWriter(tmp_path / 'a', compression='lz4')
    with pytest.raises(BagError, match='chunk_size'):
        bag.BagWriter(tmp_path / 'a', chunk_size=0)
    with pytest.raises(BagError, match='flush_period'):
        bag.BagWriter(tmp_path / 'a', flush_period=0.0)
    writer = bag.BagWriter(tmp_path / 'a')
    with pytest.raises(BagError, match='not started'):
        writer.write('/x1', b'', 0)
    with writer:
        writer.add_topic('/x1', TOPICS['/x1'])
        writer.add_topic('/x1', TOPICS['/x1'])  # the same again is fine
        with pytest.raises(BagError, match='already recorded as'):
            writer.add_topic('/x1', TOPICS['/state'])
        with pytest.raises(BagError, match='was not added'):
            writer.write('/state', b'\x00\x01\x00\x00', 1)
        with pytest.raises(BagError, match='offered_qos_profiles'):
            writer.add_topic('/y', TOPICS['/x1'], 'history: [')
    assert writer.closed
    assert writer.close()['message_count'] == 0
    assert_metadata_matches_file(tmp_path / 'a')


def test_a_bag_is_finished_when_the_block_raises(tmp_path):
    with pytest.raises(RuntimeError, match='boom'):
        with bag.BagWriter(tmp_path / 'run') as writer:
            writer.add_topic('/x1', TOPICS['/x1'])
            writer.write('/x1', serialize_message(make_message('/x1', 0)), 5, 6)
            raise RuntimeError('boom')
    assert assert_metadata_matches_file(tmp_path / 'run')['message_count'] == 1


def test_flush_period_writes_chunks_out_before_close(tmp_path):
    now = [0.0]
    writer = bag.BagWriter(tmp_path / 'run', flush_period=0.5, clock=lambda: now[0])
    with writer:
        writer.add_topic('/x1', TOPICS['/x1'])
        data = serialize_message(make_message('/x1', 0))
        for i in range(3):
            writer.write('/x1', data, i)
        assert list(bag.read_messages(writer.files[0])) == []  # still in the open chunk
        now[0] = 0.6
        writer.write('/x1', data, 3)  # due: the chunk is closed and written
        assert len(list(bag.read_messages(writer.files[0]))) == 4
        writer.write('/x1', data, 4)
        now[0] = 1.2
        writer.maybe_flush()  # a timer does this when no message comes
        assert [m.log_time for m in bag.read_messages(writer.files[0])] == [0, 1, 2, 3, 4]
        assert not bag.McapFile.read(writer.files[0]).complete


def _chunks(mcap_path: Path) -> list:
    """Return (start, end offset, messages) of each chunk record, in file order."""
    chunks = []
    with open(mcap_path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
        for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            stream.seek(index.chunk_start_offset + 1 + 8)
            chunk = Chunk.read(ReadDataStream(stream))
            messages = [r for r in breakup_chunk(chunk) if isinstance(r, Message)]
            chunks.append((index.chunk_start_offset, index.chunk_start_offset + index.chunk_length,
                           len(messages)))
    return chunks


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_reindex_keeps_every_message_of_every_complete_chunk(tmp_path, compression):
    source = tmp_path / 'full'
    written = write_bag(source, count=60, compression=compression, chunk_size=2048)
    mcap_bytes = (source / 'full_0.mcap').read_bytes()
    chunks = _chunks(source / 'full_0.mcap')
    ends = [end for _, end, _ in chunks]
    assert len(ends) >= 4
    order = sorted(written, key=lambda e: e[3])
    cuts = {
        'after the header': 30,
        'inside the first chunk': ends[0] - 100,
        'right after chunk 2': ends[1],
        'inside chunk 3': (ends[1] + ends[2]) // 2,
        'before the summary': ends[-1] + 40,
        'inside the summary': len(mcap_bytes) - 60,
    }
    for label, cut in cuts.items():
        bag_dir = tmp_path / label.replace(' ', '_')
        bag_dir.mkdir()
        mcap_path = bag_dir / f'{bag_dir.name}_0.mcap'
        mcap_path.write_bytes(mcap_bytes[:cut])
        kept = messages_of_complete_chunks(mcap_bytes[:cut])
        complete_chunks = sum(1 for end in ends if end <= cut)
        assert len(kept) == sum(n for _, end, n in chunks if end <= cut), label
        bag.reindex(bag_dir)
        assert_metadata_matches_file(bag_dir)
        got = list(bag.read_messages(bag_dir))
        assert [(m.log_time, m.data) for m in got] == kept, label
        assert [(m.log_time, m.data) for m in got] == [
            (e[3], e[2]) for e in order[:len(got)]], label
        if complete_chunks:
            assert_decoded_equal(bag_dir, order[:len(got)])
        if label == 'inside the summary':
            assert len(got) == len(written)
        if label == 'after the header':
            assert got == []
        assert 'reindex' not in bag.info(bag_dir)


def test_reindex_stops_at_a_damaged_chunk(tmp_path):
    source = tmp_path / 'run'
    written = write_bag(source, count=40, chunk_size=2048)
    start, end, _ = _chunks(source / 'run_0.mcap')[2]
    data = bytearray((source / 'run_0.mcap').read_bytes())
    data[(start + end) // 2] ^= 0xFF  # a byte of the third chunk's messages
    (source / 'run_0.mcap').write_bytes(bytes(data))
    with pytest.raises(BagError, match='damaged'):
        list(bag.read_messages(source))
    (source / 'metadata.yaml').unlink()
    metadata = bag.reindex(source)
    got = list(bag.read_messages(source))
    order = sorted(written, key=lambda e: e[3])
    assert 0 < len(got) < len(written)
    assert [(m.log_time, m.data) for m in got] == [(e[3], e[2]) for e in order[:len(got)]]
    assert metadata['message_count'] == len(got)
    assert_metadata_matches_file(source)


def test_reindex_of_a_finished_bag_changes_nothing_readable(tmp_path):
    written = write_bag(tmp_path / 'run', count=10, compression='zstd', chunk_size=1024)
    before = load_metadata(tmp_path / 'run')
    bag.reindex(tmp_path / 'run')
    assert load_metadata(tmp_path / 'run') == before
    assert_decoded_equal(tmp_path / 'run', written)


def test_killed_bag_reads_up_to_its_last_chunk(tmp_path):
    written = write_bag(tmp_path / 'run', count=30, chunk_size=1024)
    mcap_path = tmp_path / 'run' / 'run_0.mcap'
    ends = [end for _, end, _ in _chunks(mcap_path)]
    mcap_path.write_bytes(mcap_path.read_bytes()[:ends[2] + 5])
    (tmp_path / 'run' / 'metadata.yaml').unlink()
    got = list(bag.read_messages(tmp_path / 'run'))
    order = sorted(written, key=lambda e: e[3])
    assert [(m.log_time, m.data) for m in got] == [(e[3], e[2]) for e in order[:len(got)]]
    assert got
    text = bag.info(tmp_path / 'run')
    assert 'no summary' in text and 'pendulum3d bag reindex' in text
    assert f'Messages:          {len(got)}' in text


def test_info_lists_topics_counts_rates(tmp_path):
    write_bag(tmp_path / 'run', count=11, compression='zstd')
    text = bag.info(tmp_path / 'run')
    assert 'Files:             run_0.mcap' in text
    assert 'Storage id:        mcap' in text
    assert 'Messages:          56' in text
    assert 'Compression:       zstd (MCAP chunks)' in text
    assert 'Bag size:' in text and 'KiB' in text
    lines = {line.split('Topic: ')[1].split()[0]: line
             for line in text.splitlines() if 'Topic: ' in line}
    assert set(lines) == set(TOPICS)
    for topic, type_name in TOPICS.items():
        assert f'Type: {type_name} ' in lines[topic]
        assert 'Serialization Format: cdr' in lines[topic]
    assert 'Count: 11 ' in lines['/x1'] and 'Count:  1 ' in lines['/active_controller']
    assert 'Rate: n/a' in lines['/active_controller']
    # Ten steps of STEP_NS plus the writer's index offset of 5 ns per step: about 1 kHz.
    rate = float(lines['/x1'].split('Rate: ')[1].split()[0])
    assert rate == pytest.approx(1e9 / (STEP_NS + 5), rel=1e-6)
    summary = bag.summarize(tmp_path / 'run')
    assert summary.complete and summary.message_count == 56
    assert 'Duration:          0.0' in text


def test_flatten_names_columns_by_path_and_index():
    flat = bag.flatten(make_message('/command', 2))
    assert flat['header.stamp.sec'] == 3
    assert flat['header.frame_id'] == 'body'
    assert flat['joint_names.1'] == 'j2'
    assert flat['points.0.transforms.0.rotation.x'] == 2.5
    assert flat['points.0.accelerations.1.angular.z'] == 4.0
    assert flat['points.0.time_from_start.nanosec'] == 2000
    state = bag.flatten(make_message('/state', 1))
    assert state['pose.pose.orientation.w'] == 0.999
    assert state['pose.covariance.7'] == 1.5
    assert len([k for k in state if k.startswith('twist.covariance.')]) == 36
    assert bag.flatten(make_message('/x1', 0))['vector.x'] == 0.0
    assert bag.flatten({'a': {'b': [1, 2]}, 'c': b'\x07'}) == {'a.b.0': 1, 'a.b.1': 2, 'c': 7}
    assert bag.flatten(make_message('/x1', 0), prefix='x1')['x1.vector.z'] == 1e300


def test_export_csv_one_file_per_topic(tmp_path):
    written = write_bag(tmp_path / 'run', count=4)
    paths = bag.export_csv(tmp_path / 'run', tmp_path / 'csv')
    assert [p.name for p in paths] == sorted(
        f'{t.strip("/")}.csv' for t in TOPICS)
    import csv
    with open(tmp_path / 'csv' / 'state.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    states = [e for e in written if e[0] == '/state']
    assert len(rows) == len(states)
    assert list(rows[0])[:4] == ['log_time_ns', 'publish_time_ns', 'header.stamp.sec',
                                 'header.stamp.nanosec']
    for row, (_, msg, _, log_time, publish_time) in zip(rows, states):
        assert int(row['log_time_ns']) == log_time
        assert int(row['publish_time_ns']) == publish_time
        for name, value in bag.flatten(msg).items():
            assert type(value)(row[name]) == value
    with open(tmp_path / 'csv' / 'command.csv', newline='') as stream:
        header = next(iter(csv.reader(stream)))
    assert 'points.0.transforms.0.rotation.x' in header


def test_bag_cli_info_export_reindex(tmp_path, capsys):
    parser = argparse.ArgumentParser(prog='pendulum3d')
    bag_cli.register(parser.add_subparsers(dest='command', required=True))
    write_bag(tmp_path / 'run', count=3)

    args = parser.parse_args(['bag', 'info', str(tmp_path / 'run')])
    assert args.func(args) == 0
    assert 'Topic: /state' in capsys.readouterr().out

    args = parser.parse_args(['bag', 'export', str(tmp_path / 'run'), '--csv',
                              str(tmp_path / 'out')])
    assert args.func(args) == 0
    assert 'x1.csv' in capsys.readouterr().out
    assert (tmp_path / 'out' / 'x1.csv').is_file()

    shutil.copytree(tmp_path / 'run', tmp_path / 'copy')
    (tmp_path / 'copy' / 'metadata.yaml').unlink()
    args = parser.parse_args(['bag', 'reindex', str(tmp_path / 'copy')])
    assert args.func(args) == 0
    assert 'reindexed' in capsys.readouterr().out
    assert load_metadata(tmp_path / 'copy')['message_count'] == 16

    with pytest.raises(SystemExit):
        parser.parse_args(['bag', 'export', str(tmp_path / 'run')])  # --csv is required
    args = parser.parse_args(['bag', 'info', str(tmp_path / 'nothing')])
    with pytest.raises(BagError, match='no bag'):
        args.func(args)
