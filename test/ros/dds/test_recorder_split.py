"""
The recorder splits its bag like ``ros2 bag record --max-bag-size/--max-bag-duration``.

The recorder of this source tree runs in its own process (``python -c`` on its ``main``, so
the tree under test is the one recording, installed or not); the publishers live in this
test process, over loopback DDS. Each file must be a complete MCAP that mcap reads, and
rosbags, reading every file metadata.yaml lists, must find every message published.
"""

import os
import signal
import sys
import time

from helpers.bags import make_message, rosbags_messages, TOPICS
from helpers.paths import REPO
from helpers.processes import claim_domains
from helpers.recorder import (DATA_QOS, publisher_node, recorder_environment, RecorderProcess,
                              TIMEOUT, wait_acked, wait_matched, wait_until)
from mcap.reader import make_reader
from pendulum3d_ros import bag
import pytest
import yaml


DOMAIN_ID = claim_domains()
MAIN = ('import sys; sys.argv[0] = "recorder"; '
        'from pendulum3d_ros.ros.nodes.recorder import main; sys.exit(main())')


class TreeRecorder(RecorderProcess):
    """The recorder of this source tree (not the installed executable) in a subprocess."""

    cwd = REPO

    def program(self) -> list:
        """Return the command that starts this tree's recorder."""
        return [sys.executable, '-c', MAIN]


@pytest.fixture
def ros_env(monkeypatch):
    env = recorder_environment(DOMAIN_ID, monkeypatch)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO), env.get('PYTHONPATH')]))
    return env


@pytest.fixture
def node(ros_env):
    with publisher_node('split_test_publisher') as publisher:
        yield publisher


@pytest.mark.parametrize('parameters', [
    ('max_bag_size:=20000', 'chunk_size:=4000'),
    ('max_bag_duration:=0.3', 'chunk_size:=4000'),
], ids=['size', 'duration'])
def test_recorder_splits_into_complete_files(node, ros_env, tmp_path, parameters):
    publisher = node.create_publisher(type(make_message('/state', 0)), '/state', DATA_QOS)
    recorder = TreeRecorder(ros_env, tmp_path / 'run', tmp_path / 'run.log',
                            'flush_period:=0.05', *parameters)
    try:
        wait_matched({'/state': publisher}, recorder)
        sent = []
        for i in range(400):
            msg = make_message('/state', i)
            publisher.publish(msg)
            sent.append(msg)
            if i % 50 == 49:
                wait_acked({'/state': publisher})
                time.sleep(0.1)       # 0.4 s of log time in all, for the duration split
        wait_acked({'/state': publisher})
        wait_until(lambda: sum(1 for _ in bag.read_messages(tmp_path / 'run')) == 400,
                   'the 400 messages to reach the disk', recorder, timeout=TIMEOUT)
        assert recorder.stop(signal.SIGINT) == 0, recorder.text()
    finally:
        recorder.close()
    run = tmp_path / 'run'
    metadata = yaml.safe_load((run / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    names = metadata['relative_file_paths']
    assert len(names) >= 3, recorder.text()
    assert names == [f'run_{n}.mcap' for n in range(len(names))]
    assert sorted(p.name for p in run.glob('*.mcap')) == sorted(names)
    for entry in metadata['files']:
        with open(run / entry['path'], 'rb') as stream:
            stats = make_reader(stream).get_summary().statistics
        assert stats.message_count == entry['message_count']
    assert metadata['message_count'] == 400
    others, counts = rosbags_messages(run)
    assert counts == {'/state': 400}
    assert [bag.flatten(m) for _, m, _ in others] == [bag.flatten(m) for m in sent]
    assert TOPICS['/state'] == metadata['topics_with_message_count'][0]['topic_metadata'][
        'type']
