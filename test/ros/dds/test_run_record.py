"""`pendulum3d run --record`: the bag alone reproduces the run's summary."""

import json
import subprocess

from helpers.runs import run_keeping_samples
from pendulum3d_ros import bag
from pendulum3d_ros.analysis.metrics import bag_metrics
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros import environment, msg_convert
from pendulum3d_ros.ros.environment import executable
from pendulum3d_ros.ros.launch import run_closed_loop
from pendulum3d_ros.ros.node_set import NodeSet, OVERRIDES
import pytest
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory


def test_bag_metrics_equal_the_run_summary(domain_id, tmp_path):
    record = tmp_path / 'tracking_gfntsmc'
    outcome = run_keeping_samples('tracking', controller='gfntsmc', duration=1.5,
                                  domain=domain_id, record=str(record),
                                  logs=str(tmp_path / 'logs'),
                                  parameters={'torque_timeout': 120.0}, viz=False)
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0, 'recorder': 0}
    from_bag = bag_metrics(record)
    for key, value in outcome.summary.items():
        if key != 'wall_time_s':
            assert from_bag[key] == value, key
    # Every state the monitor saw is in the bag (the first may be there twice: the plant
    # re-sends it until the first torque arrives), and the command (a point of a batch),
    # torque, x1 and s of each.
    stamps = [bag.leading_stamp_ns(m.data) for m in bag.read_messages(record, ['/state'])]
    assert set(stamps) == set(outcome.samples['state'])
    assert len(stamps) - len(set(stamps)) == stamps.count(0) - 1
    commanded = {ns for m in bag.read_messages(record, ['/command'])
                 for ns, _ in msg_convert.command_from_msg(
                     deserialize_message(m.data, MultiDOFJointTrajectory))}
    assert set(stamps) <= commanded
    for topic in ('/torque', '/x1', '/s'):
        answered = {bag.leading_stamp_ns(m.data) for m in bag.read_messages(record, [topic])}
        assert set(stamps) <= answered, topic
    metadata = bag.read_metadata(record)
    assert metadata['custom_data']['controller'] == 'gfntsmc'
    # What every node was told is the shared description's (the launch file's too).
    described = NodeSet.load('tracking', controller='gfntsmc', duration=1.5, record=str(record),
                             monitor=True, monitor_samples=True,
                             parameters={'torque_timeout': 120.0}, viz=False)
    assert (tmp_path / 'logs' / OVERRIDES).read_text() == described.overrides_text()
    assert metadata['custom_data'] == described.custom_data()


def test_run_refuses_to_overwrite_a_recording(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(ParameterError, match='already exists: refusing to overwrite'):
        run_closed_loop(RunSpec('upright', record=str(tmp_path / 'exists'),
                                viz=False), progress=False)


def test_run_cli_json_and_record(domain_id, tmp_path):
    out = tmp_path / 'run.json'
    completed = subprocess.run(
        [str(executable('pendulum3d')), 'run', '--scenario', 'upright',
         '--controller', 'gsmc', '--duration', '1', '--json', str(out), '--record',
         str(tmp_path / 'bag'), '--compression', 'zstd'],
        env=environment.ros_environment(domain_id), capture_output=True, text=True, timeout=300)
    assert completed.returncode == 0, completed.stderr
    summary = json.loads(out.read_text())
    assert summary['controller'] == 'gsmc' and summary['steps'] == 1000
    assert 'real-time factor' in completed.stderr           # progress was shown
    info = subprocess.run([str(executable('pendulum3d')), 'bag', 'info',
                           str(tmp_path / 'bag')], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and '/torque' in info.stdout and 'zstd' in info.stdout


def test_run_record_splits_by_size(domain_id, tmp_path):
    record = tmp_path / 'split'
    outcome = run_closed_loop(RunSpec('upright', controller='gsmc', duration=1.0, domain=domain_id,
                                      record=str(record), logs=str(tmp_path / 'logs'),
                                      parameters={'torque_timeout': 120.0}, max_bag_size=300_000,
                                      viz=False), progress=False)
    assert outcome.exit_codes == {'plant': 0, 'controller': 0, 'reference': 0, 'recorder': 0}
    metadata = bag.read_metadata(record)
    names = metadata['relative_file_paths']
    assert len(names) >= 2 and names == [f'split_{n}.mcap' for n in range(len(names))]
    assert sum(f['message_count'] for f in metadata['files']) == metadata['message_count']
    from_bag = bag_metrics(record)
    for key, value in outcome.summary.items():
        if key != 'wall_time_s':
            assert from_bag[key] == value, key
