"""
`pendulum3d bag convert`: what ``ros2 bag convert`` is used for, checked by other readers.

Inputs: rosbag2's own bags (``../shared/fixtures/rosbag2``: ``wbag`` split into five zstd
files, ``talker`` with a metadata.yaml of version 4, ``cdr_test`` of types not installed here)
and a bag of the package's writer. Every output is opened by rosbags' rosbag2 reader (which
reads metadata.yaml) and by mcap's and mcap_ros2's readers, file by file; what they read is
compared with what mcap's reader reads from the input (rosbags reads no message of
``talker``, whose channel ids are not in metadata.yaml's order), never with this package's
reader.
"""

from pathlib import Path

from helpers.bags import messages_of_complete_chunks, rosbags_raw, write_bag
from helpers.paths import FIXTURES
from mcap.reader import make_reader
from mcap_ros2.reader import read_ros2_messages
from pendulum3d_ros import bag
from pendulum3d_ros.cli.main import main as cli_main
from pendulum3d_ros.core.exceptions import BagError
import pytest
import yaml


def fixture(name: str) -> Path:
    path = FIXTURES / name
    if not (path / 'metadata.yaml').is_file():
        pytest.skip(f'rosbag2 fixture {path} is not there (../shared/fixtures beside the repo)')
    return path


def mcap_read(bag_dir):
    """Return [(topic, log time, bytes)] as mcap's reader reads the files metadata.yaml lists."""
    out = []
    for name in metadata_of(bag_dir)['relative_file_paths']:
        with open(bag_dir / name, 'rb') as stream:
            out += [(channel.topic, message.log_time, message.data) for _, channel, message
                    in make_reader(stream).iter_messages(log_time_order=True)]
    return out


def per_topic(messages) -> dict:
    out = {}
    for topic, log_time, data in messages:
        out.setdefault(topic, []).append((log_time, data))
    return out


def metadata_of(bag_dir: Path) -> dict:
    return yaml.safe_load((bag_dir / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


def check_output(bag_dir: Path) -> dict:
    """Open every file with mcap and mcap_ros2; check metadata.yaml's counts against them."""
    metadata = metadata_of(bag_dir)
    assert metadata['version'] == 9
    total = 0
    for entry, name in zip(metadata['files'], metadata['relative_file_paths']):
        assert entry['path'] == name
        with open(bag_dir / name, 'rb') as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            count = sum(1 for _ in reader.iter_messages())
        assert summary.statistics.message_count == count == entry['message_count']
        decoded = list(read_ros2_messages(str(bag_dir / name)))
        assert len(decoded) == count
        total += count
    assert metadata['message_count'] == total
    assert sum(t['message_count'] for t in metadata['topics_with_message_count']) == total
    return metadata


def convert(*args) -> int:
    return cli_main(['bag', 'convert', *map(str, args)])


def test_a_split_foreign_bag_merges_into_one_file(tmp_path):
    source = fixture('wbag')
    assert convert(source, tmp_path / 'merged', '--compression', 'none') == 0
    metadata = check_output(tmp_path / 'merged')
    assert metadata['relative_file_paths'] == ['merged_0.mcap']
    expected, expected_counts = rosbags_raw(source, check_total=True)
    got, counts = rosbags_raw(tmp_path / 'merged', check_total=True)
    assert len(expected) == 6074
    assert counts == expected_counts
    assert per_topic(got) == per_topic(expected) == per_topic(mcap_read(source))
    assert mcap_read(tmp_path / 'merged') == got
    with open(tmp_path / 'merged' / 'merged_0.mcap', 'rb') as stream:
        compressions = {c.compression for c in make_reader(stream).get_summary().chunk_indexes}
    assert compressions == {''}


def test_one_file_splits_by_size_and_by_duration(tmp_path):
    written = write_bag(tmp_path / 'source', count=400)
    expected, _ = rosbags_raw(tmp_path / 'source', check_total=True)
    assert convert(tmp_path / 'source', tmp_path / 'by_size', '--max-bag-size', 20_000,
                   '--compression', 'zstd') == 0
    assert convert(tmp_path / 'source', tmp_path / 'by_time', '--max-bag-duration',
                   '0.1') == 0
    for name in ('by_size', 'by_time'):
        metadata = check_output(tmp_path / name)
        assert len(metadata['relative_file_paths']) >= 3, name
        got, _ = rosbags_raw(tmp_path / name, check_total=True)
        assert per_topic(got) == per_topic(expected), name
    assert len(expected) == len(written)
    for entry in metadata_of(tmp_path / 'by_time')['files']:
        assert entry['duration']['nanoseconds'] <= 100_000_000


def test_topics_and_a_window_are_kept(tmp_path):
    source = fixture('talker')
    expected = mcap_read(source)
    first = min(t for _, t, _ in expected)
    assert convert(source, tmp_path / 'cut', '--topics', '/topic', '--start', '1',
                   '--end', '3') == 0
    check_output(tmp_path / 'cut')
    got, counts = rosbags_raw(tmp_path / 'cut', check_total=True)
    wanted = [m for m in expected
              if m[0] == '/topic' and first + 1e9 <= m[1] <= first + 3e9]
    assert 0 < len(wanted) < 10
    assert got == wanted and counts == {'/topic': len(wanted)}
    assert convert(source, tmp_path / 'dropped', '--exclude-topics', '/rosout') == 0
    metadata = check_output(tmp_path / 'dropped')
    got, _ = rosbags_raw(tmp_path / 'dropped', check_total=True)
    assert got == [m for m in expected if m[0] != '/rosout']
    names = [t['topic_metadata']['name'] for t in metadata['topics_with_message_count']]
    assert names == ['/parameter_events', '/topic']       # the empty topic stays listed
    qos = metadata['topics_with_message_count'][1]['topic_metadata']['offered_qos_profiles']
    assert qos[0]['reliability'] == 'reliable' and qos[0]['durability'] == 'volatile'


def test_types_not_installed_compress_and_decode_from_the_schema(tmp_path):
    source = fixture('cdr_test')
    assert convert(source, tmp_path / 'zstd', '--compression', 'zstd') == 0
    check_output(tmp_path / 'zstd')
    with open(tmp_path / 'zstd' / 'zstd_0.mcap', 'rb') as stream:
        summary = make_reader(stream).get_summary()
    assert {c.compression for c in summary.chunk_indexes} == {'zstd'}
    expected = mcap_read(source)
    got, _ = rosbags_raw(tmp_path / 'zstd', check_total=True)
    assert got == expected and len(got) == 7
    types = {m.schema.name for m in read_ros2_messages(str(tmp_path / 'zstd' / 'zstd_0.mcap'))}
    assert types == {'test_msgs/msg/BasicTypes', 'test_msgs/msg/Arrays'}


def test_the_run_description_goes_over(tmp_path):
    write_bag(tmp_path / 'source', count=5, custom_data={'scenario': 'upright', 'dt': '0.001'})
    assert convert(tmp_path / 'source', tmp_path / 'copy') == 0
    custom = metadata_of(tmp_path / 'copy')['custom_data']
    assert custom == {'scenario': 'upright', 'dt': '0.001'}


@pytest.mark.parametrize(('args', 'message'), [
    (['{missing}', '{out}'], 'no bag at'),
    (['{talker}', '{talker}'], 'is the input bag'),
    (['{talker}', '{exists}'], 'already exists'),
    (['{talker}', '{out}', '--topics', '/nope'], 'holds no topic /nope'),
    (['{talker}', '{out}', '--exclude-topics', '/nope'], 'holds no topic /nope'),
    (['{talker}', '{out}', '--start', '60'], 'past the end'),
    (['{talker}', '{out}', '--start', '2', '--end', '1'], 'comes before the window start 2 s'),
], ids=['missing-bag', 'output-is-input', 'output-exists', 'topic', 'excluded-topic',
        'window-past-end', 'window-reversed'])
def test_bad_input_is_named(tmp_path, capsys, args, message):
    names = {'missing': tmp_path / 'missing', 'out': tmp_path / 'out',
             'talker': fixture('talker'), 'exists': tmp_path}
    assert convert(*[a.format(**names) for a in args]) == 2
    error = capsys.readouterr().err
    assert error.startswith('pendulum3d: error: ') and message in error
    assert not (tmp_path / 'out').exists()


def test_qos_of_older_metadata_versions_reads_as_version_9():
    old = {'history': 3, 'depth': 0, 'reliability': 1, 'durability': 2,
           'deadline': {'sec': 2147483647, 'nsec': 4294967295},
           'lifespan': {'sec': 10, 'nsec': 0}, 'liveliness': 1,
           'liveliness_lease_duration': {'sec': 0, 'nsec': 0},
           'avoid_ros_namespace_conventions': False}
    assert bag.normalize_qos_profile(old) == bag.qos_profile_dict(
        history='unknown', depth=0, reliability='reliable', durability='volatile',
        lifespan_ns=10_000_000_000, liveliness_lease_duration_ns=0)
    named = bag.qos_profile_dict(history='keep_last', depth=7, durability='transient_local')
    assert bag.normalize_qos_profile(named) == named
    with pytest.raises(BagError, match='reliability 9 is not one of the rmw values'):
        bag.normalize_qos_profile({'reliability': 9})
    with pytest.raises(BagError, match="durability 'sticky' is not one of"):
        bag.normalize_qos_profile({'durability': 'sticky'})


def test_a_killed_recording_converts_up_to_its_last_chunk(tmp_path):
    write_bag(tmp_path / 'run', count=40, chunk_size=2048)
    mcap_path = tmp_path / 'run' / 'run_0.mcap'
    data = mcap_path.read_bytes()
    cut = data[:len(data) * 2 // 3]          # inside a chunk, no summary: a hard kill
    mcap_path.write_bytes(cut)
    (tmp_path / 'run' / 'metadata.yaml').unlink()
    kept = messages_of_complete_chunks(cut)
    assert 0 < len(kept) < 40 * 6
    assert convert(tmp_path / 'run', tmp_path / 'whole') == 0
    check_output(tmp_path / 'whole')
    got, _ = rosbags_raw(tmp_path / 'whole', check_total=True)
    assert [(t, d) for _, t, d in got] == kept
