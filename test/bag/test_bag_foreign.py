"""
Bags as rosbag2 users have them: split, from other writers, of types not installed, cut off.

Split into several files, written by other writers, with message types this package does not
have, cut off by a kill; no DDS.

Foreign bags are written with rosbags' rosbag2 writer (MCAP storage), including a message
type defined here only as a .msg text (``pendulum_probe_msgs/msg/Probe``, installed nowhere).
What `pendulum3d_ros.bag` reads is compared with independent readers: rosbags' reader (over
every file of a split bag) and its type store, mcap's own readers (`make_reader`,
`breakup_chunk`) and mcap_ros2's decoder.
"""

import csv
import struct
import tracemalloc

from helpers.bags import rosbags_raw
from helpers.foreign_bags import (merge_into_split_bag, PROBE, START_NS, typestore, VECTOR,
                                  write_rosbags_bag)
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.records import Message
from mcap.stream_reader import breakup_chunk
from pendulum3d_ros import bag
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.bag.reader import _chunk_records
from pendulum3d_ros.core.exceptions import BagError
import pytest
import yaml


@pytest.fixture
def split_rosbags_bag(tmp_path):
    """Return a rosbags bag in three files, overlapping in log time, and what it holds."""
    parts = []
    written = []
    for number, (offset, every) in enumerate(((0, 3), (1_000_000, 3), (2_000_000, 3))):
        part = tmp_path / f'part{number}'
        written += write_rosbags_bag(part, steps=40, time_offset=offset, every=every)
        parts.append(part)
    return merge_into_split_bag(parts, tmp_path / 'split'), written


# --------------------------------------------------------------------------------------------


def test_rosbags_bag_with_a_type_not_installed_reads_like_rosbags_reads_it(tmp_path):
    written = write_rosbags_bag(tmp_path / 'foreign', steps=30)
    with pytest.raises(BagError, match='not installed'):
        bag.message_definition(PROBE)           # the type is nowhere here
    got = list(bag.read_messages(tmp_path / 'foreign'))
    expected, counts = rosbags_raw(tmp_path / 'foreign')
    assert [(m.topic, m.log_time, m.data) for m in got] == expected
    assert sorted(expected, key=lambda e: e[1]) == sorted(written, key=lambda e: e[1])
    probes = [m for m in got if m.topic == '/probe']
    assert probes[0].type_name == PROBE and probes[0].schema.encoding == 'ros2msg'
    store = typestore()
    for message in probes:
        mine = bag.flatten(bag.decode_message(message))
        theirs = bag.flatten(store.deserialize_cdr(message.data, PROBE))
        assert mine == theirs
        assert mine['label'].startswith('probe ')
    summary = bag.summarize(tmp_path / 'foreign')
    assert summary.complete
    assert {t.name: t.message_count for t in summary.topics} == counts
    assert summary.message_count == len(written)


def test_export_of_a_type_not_installed(tmp_path):
    write_rosbags_bag(tmp_path / 'foreign', steps=12)
    paths = bag.export_csv(tmp_path / 'foreign', tmp_path / 'csv')
    assert [p.name for p in paths] == ['active_controller.csv', 'probe.csv', 's.csv',
                                       'torque.csv', 'x1.csv']
    assert not list((tmp_path / 'csv').glob('*.part'))
    with open(tmp_path / 'csv' / 'probe.csv', newline='', encoding='utf-8') as stream:
        rows = list(csv.DictReader(stream))
    store = typestore()
    expected, _ = rosbags_raw(tmp_path / 'foreign')
    probes = [(t, raw) for topic, t, raw in expected if topic == '/probe']
    assert len(rows) == len(probes) == 12
    # counts has 0..3 elements: columns counts.0..counts.2 appear after the first rows.
    assert [n for n in rows[0] if n.startswith('counts.')] == ['counts.0', 'counts.1',
                                                               'counts.2']
    for row, (log_time, raw) in zip(rows, probes):
        assert int(row['log_time_ns']) == log_time
        flat = bag.flatten(store.deserialize_cdr(raw, PROBE))
        for name, value in flat.items():
            assert type(value)(row[name]) == value, name
        for column in ('counts.0', 'counts.1', 'counts.2'):
            if column not in flat:
                assert row[column] == ''


def test_split_rosbags_bag_reads_as_one_bag_in_log_time_order(split_rosbags_bag):
    bag_dir, written = split_rosbags_bag
    got = list(bag.read_messages(bag_dir))
    by_file, counts = rosbags_raw(bag_dir)
    # rosbags reads the files one after the other; one bag in log time order is its sort.
    expected = sorted(by_file, key=lambda e: e[1])
    assert expected != by_file            # the files overlap: a merge is needed
    assert len(got) == len(written) == len(expected)
    assert [(m.topic, m.log_time, m.data) for m in got] == expected
    only = list(bag.read_messages(bag_dir, topics=['/probe', '/x1']))
    assert [(m.topic, m.log_time, m.data) for m in only] == [
        e for e in expected if e[0] in ('/probe', '/x1')]
    text = bag.info(bag_dir)
    assert 'Files:             split_0.mcap\n' in text
    assert ' ' * 19 + 'split_1.mcap\n' in text and ' ' * 19 + 'split_2.mcap\n' in text
    assert f'Messages:          {len(written)}' in text
    summary = bag.summarize(bag_dir)
    assert {t.name: t.message_count for t in summary.topics} == counts
    assert summary.start_time == expected[0][1] and summary.end_time == expected[-1][1]
    x1 = [e[1] for e in expected if e[0] == '/x1']
    topic = next(t for t in summary.topics if t.name == '/x1')
    assert (topic.first_time, topic.last_time) == (x1[0], x1[-1])
    with pytest.raises(BagError, match='split into 3 files'):
        bag.find_mcap(bag_dir)


def test_metrics_and_export_of_a_split_foreign_bag(split_rosbags_bag, tmp_path):
    bag_dir, written = split_rosbags_bag
    notes = []
    summary = bag_metrics(bag_dir, note=notes.append)
    # Three runs of 40 steps with the same stamps: the join keeps each stamp once.
    assert summary['steps'] == 40
    assert summary['controller'] == 'gsmc'
    paths = bag.export_csv(bag_dir, tmp_path / 'csv')
    with open(tmp_path / 'csv' / 'x1.csv', newline='') as stream:
        rows = list(csv.DictReader(stream))
    assert [int(r['log_time_ns']) for r in rows] == sorted(
        t for topic, t, _ in written if topic == '/x1')
    assert len(paths) == 5


def test_a_listed_file_that_is_missing_is_named(split_rosbags_bag):
    bag_dir, _ = split_rosbags_bag
    (bag_dir / 'split_1.mcap').unlink()
    with pytest.raises(BagError, match='lists split_1.mcap, which is not there'):
        list(bag.read_messages(bag_dir))


def _vector_bytes(ns, v):
    sec, nanosec = divmod(ns, 1_000_000_000)
    # Encapsulation, stamp, frame_id 'body' with its NUL, padding to 8 from the body's start.
    return (b'\x00\x01\x00\x00' + struct.pack('<iII', sec, nanosec, 5) + b'body\x00'
            + b'\x00' * 7 + struct.pack('<ddd', *v))


def write_split_bag(path, steps, **options):
    """Write /x1 and /s for ``steps`` steps with `BagWriter`; return (topic, log, data)."""
    written = []
    with bag.BagWriter(path, flush_period=None, **options) as writer:
        writer.add_topic('/x1', VECTOR)
        writer.add_topic('/s', VECTOR)
        for k in range(steps):
            for number, topic in enumerate(('/x1', '/s')):
                data = _vector_bytes(k * 1_000_000, (0.1 * k, -0.5, float(number)))
                log = START_NS + k * 1_000_000 + number
                writer.write(topic, data, log, k * 1_000_000)
                written.append((topic, log, data))
    return written


def test_writer_splits_by_size_into_complete_files(tmp_path):
    written = write_split_bag(tmp_path / 'run', 3000, max_bag_size=40_000, chunk_size=8_000)
    files = sorted(p.name for p in (tmp_path / 'run').glob('*.mcap'))
    metadata = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    assert len(files) >= 4
    assert metadata['relative_file_paths'] == [f'run_{n}.mcap' for n in range(len(files))]
    total = 0
    for entry in metadata['files']:
        path = tmp_path / 'run' / entry['path']
        with open(path, 'rb') as stream:      # each file a complete MCAP: mcap reads it
            reader = make_reader(stream)
            summary = reader.get_summary()
            stats = summary.statistics
            assert {c.topic for c in summary.channels.values()} == {'/x1', '/s'}
            records = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert stats.message_count == entry['message_count']
        assert entry['starting_time']['nanoseconds_since_epoch'] == stats.message_start_time
        assert len(records) == 1
        total += stats.message_count
        if entry is not metadata['files'][-1]:
            # Split at the first message once the written chunks reach the size.
            assert 40_000 <= path.stat().st_size <= 40_000 + 2 * 8_000 + 4_000
    assert total == metadata['message_count'] == len(written)
    expected, counts = rosbags_raw(tmp_path / 'run')
    assert expected == sorted(written, key=lambda e: e[1])
    assert counts == {'/x1': 3000, '/s': 3000}
    got = list(bag.read_messages(tmp_path / 'run'))
    assert [(m.topic, m.log_time, m.data) for m in got] == expected
    assert bag.summarize(tmp_path / 'run').message_count == len(written)


def test_writer_splits_by_duration(tmp_path):
    written = write_split_bag(tmp_path / 'run', 1000, max_bag_duration=0.25)
    metadata = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    # A file ends before the first message more than 0.25 s after its first: /x1 of step 250
    # (0.25 s after /x1 of step 0) is in the first file, /s of step 250 (+1 ns) opens the next.
    assert [f['message_count'] for f in metadata['files']] == [501, 501, 501, 497]
    for entry in metadata['files']:
        assert entry['duration']['nanoseconds'] <= 250_000_000 + 1
    assert [(m.topic, m.log_time, m.data) for m in bag.read_messages(tmp_path / 'run')] == (
        sorted(written, key=lambda e: e[1]))
    with pytest.raises(BagError, match='max_bag_duration'):
        bag.BagWriter(tmp_path / 'x', max_bag_duration=-1.0)
    with pytest.raises(BagError, match='max_bag_size'):
        bag.BagWriter(tmp_path / 'x', max_bag_size=-5)


def test_killed_split_recording_reads_then_reindexes(tmp_path):
    written = write_split_bag(tmp_path / 'run', 3000, max_bag_size=40_000, chunk_size=8_000)
    run = tmp_path / 'run'
    (run / 'metadata.yaml').unlink()      # killed: close never wrote it
    files = sorted(run.glob('*.mcap'), key=lambda p: int(p.stem.rsplit('_', 1)[1]))
    last = files[-1]
    with open(last, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    final = max(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    data = last.read_bytes()
    last.write_bytes(data[:final.chunk_start_offset + final.chunk_length // 2])  # inside it
    got = list(bag.read_messages(run))
    order = sorted(written, key=lambda e: e[1])
    assert [(m.topic, m.log_time, m.data) for m in got] == order[:len(got)]
    assert len(got) < len(written)
    text = bag.info(run)
    assert f'{last.name} has no summary (a record cut off at byte' in text
    assert f'Messages:          {len(got)}' in text
    metadata = bag.reindex(run)
    assert metadata['relative_file_paths'] == [f.name for f in files]
    assert metadata['message_count'] == len(got)
    expected, _ = rosbags_raw(run)
    assert expected == [(m.topic, m.log_time, m.data) for m in got]
    assert 'no summary' not in bag.info(run)


@pytest.mark.parametrize('compression', ['none', 'zstd'])
def test_chunk_loop_reads_what_mcap_breakup_chunk_reads(tmp_path, compression):
    write_split_bag(tmp_path / 'ours', 400, compression=compression, chunk_size=4_000)
    write_rosbags_bag(tmp_path / 'theirs', steps=30)
    for path in (tmp_path / 'ours' / 'ours_0.mcap', tmp_path / 'theirs' / 'theirs.mcap'):
        with open(path, 'rb') as stream:
            indexes = make_reader(stream).get_summary().chunk_indexes
            assert indexes
            for index in indexes:
                stream.seek(index.chunk_start_offset + 9)
                chunk = Chunk.read(ReadDataStream(stream))
                records = breakup_chunk(chunk, validate_crc=True)
                messages, schemas, channels = _chunk_records(chunk, index.chunk_start_offset)
                reference = [r for r in records if isinstance(r, Message)]
                assert [(m[2].channel_id, m[2].sequence, m[2].log_time, m[2].publish_time,
                         m[2].data) for m in messages] == [
                    (r.channel_id, r.sequence, r.log_time, r.publish_time, r.data)
                    for r in reference]
                assert len(schemas) + len(channels) == len(records) - len(reference)


def test_every_cut_of_a_file_reads_its_complete_chunks(tmp_path):
    written = write_split_bag(tmp_path / 'run', 120, chunk_size=1_500)
    data = (tmp_path / 'run' / 'run_0.mcap').read_bytes()
    with open(tmp_path / 'run' / 'run_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    ends = sorted((c.chunk_start_offset + c.chunk_length, c) for c in summary.chunk_indexes)
    order = sorted(written, key=lambda e: e[1])
    per_chunk = []
    with open(tmp_path / 'run' / 'run_0.mcap', 'rb') as stream:
        for end, index in ends:
            stream.seek(index.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(stream))
            per_chunk.append((end, sum(isinstance(r, Message) for r in breakup_chunk(chunk))))
    cut_dir = tmp_path / 'cut'
    cut_dir.mkdir()
    target = cut_dir / 'cut_0.mcap'
    for cut in range(8, len(data), 37):
        target.write_bytes(data[:cut])
        got = list(bag.read_messages(cut_dir))
        whole = sum(n for end, n in per_chunk if end <= cut)
        assert len(got) == whole, cut
        assert [(m.topic, m.log_time, m.data) for m in got] == order[:len(got)], cut


def test_reading_holds_a_chunk_not_the_bag(tmp_path):
    write_split_bag(tmp_path / 'small', 2_000, chunk_size=16_000)
    write_split_bag(tmp_path / 'large', 40_000, chunk_size=16_000)
    peaks = {}
    for name in ('small', 'large'):
        for reading in ('messages', 'info'):
            tracemalloc.start()
            if reading == 'messages':
                for _ in bag.read_messages(tmp_path / name):
                    pass
            else:
                bag.summarize(tmp_path / name)
            peaks[name, reading] = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
    size = (tmp_path / 'large' / 'large_0.mcap').stat().st_size
    assert size > 5_000_000
    for reading in ('messages', 'info'):
        # 20 times the messages, not 20 times the memory: a chunk at a time, plus the file's
        # summary (its chunk indexes: about 600 B per chunk of 16 kB here).
        assert peaks['large', reading] < peaks['small', reading] + size / 20, peaks
        assert peaks['large', reading] < size / 10, peaks


def test_run_cli_takes_the_split_options():
    import argparse
    from pendulum3d_ros.cli import run as run_cli
    parser = argparse.ArgumentParser(prog='pendulum3d')
    run_cli.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(['run', '--record', 'x', '--max-bag-size', '1000000',
                              '--max-bag-duration', '2.5'])
    assert (args.max_bag_size, args.max_bag_duration) == (1_000_000, 2.5)
    args = parser.parse_args(['run'])
    assert (args.max_bag_size, args.max_bag_duration) == (0, 0.0)
    for bad in (['--max-bag-size', '-1'], ['--max-bag-duration', 'inf'],
                ['--max-bag-size', 'lots']):
        with pytest.raises(SystemExit):
            parser.parse_args(['run', *bad])


def test_every_bag_command_on_a_split_foreign_bag(split_rosbags_bag, tmp_path, capsys):
    import argparse
    from pendulum3d_ros.cli import bag as bag_cli
    bag_dir, written = split_rosbags_bag
    parser = argparse.ArgumentParser(prog='pendulum3d')
    bag_cli.register(parser.add_subparsers(dest='command', required=True))

    def run(*words):
        args = parser.parse_args(['bag', *words])
        assert args.func(args) == 0
        return capsys.readouterr().out

    assert f'Messages:          {len(written)}' in run('info', str(bag_dir))
    assert 'probe.csv' in run('export', str(bag_dir), '--csv', str(tmp_path / 'csv'))
    assert 'steps' in run('metrics', str(bag_dir))
    plotted = run('plot', str(bag_dir), '--out', str(tmp_path / 'figures')).split()
    # No attitude and no x2 in this bag: the sliding variable and the torque only.
    assert [p.rsplit('/', 1)[1] for p in plotted] == ['run_fig4_sliding.png',
                                                      'run_fig5_torque.png']
    before, _ = rosbags_raw(bag_dir)
    assert f'{len(written)} messages on 5 topics' in run('reindex', str(bag_dir))
    after, _ = rosbags_raw(bag_dir)
    assert after == before


def test_a_file_of_a_split_bag_that_is_not_mcap_is_named(split_rosbags_bag):
    bag_dir, _ = split_rosbags_bag
    (bag_dir / 'split_2.mcap').write_bytes(b'not an mcap file at all')
    for read in (lambda: list(bag.read_messages(bag_dir)), lambda: bag.info(bag_dir),
                 lambda: bag.reindex(bag_dir)):
        with pytest.raises(BagError, match='split_2.mcap is not an MCAP file'):
            read()
