"""
Loop health on /diagnostics over real DDS, as ROS tools read it, recorded in the run's bag.

A paced recorded run (rate 1, so it lasts its sim time in wall time at least) with the viz:
every node of the set sends a DiagnosticArray once per wall second; the bag holds them, each
status named `<node>: loop health` with its hardware id, level and keys, and `bag info`
lists the topic.
"""

from pendulum3d_ros import bag
from pendulum3d_ros.cli.main import main
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros.launch import run_closed_loop


DURATION = 3.0
OK, WARN, ERROR = 0, 1, 2
KEYS = {
    'plant': {'mode', 't_s', 'steps', 'rate_steps_per_s', 'on_time_fraction', 'late_torques',
              'missing_torques', 'timeouts', 'refused_torques'},
    'controller': {'active_law', 'anchored_at_s', 'sliding_norm', 'answers', 'refused',
                   'lost_commands'},
    'recorder': {'messages', 'lost', 'lag_s', 'stalls', 'bag'},
    'viz': {'frames_drawn', 'frames_dropped', 'every_frame'},
}


def test_every_node_reports_its_loop_health_into_the_bag(domain_id, tmp_path, capfd):
    folder = tmp_path / 'bag'
    outcome = run_closed_loop(RunSpec('upright', duration=DURATION, rate=1.0, record=str(folder),
                                      viz=True, domain=domain_id, logs=str(tmp_path)),
                              progress=False)
    assert not outcome.messages, outcome.messages
    statuses = {}
    for message in bag.read_messages(folder, topics=['/diagnostics']):
        assert message.type_name == 'diagnostic_msgs/msg/DiagnosticArray'
        array = bag.decode_message(message)
        # Every node's status in the run's sim time, as the bag's log times are.
        stamp = array.header.stamp.sec + array.header.stamp.nanosec * 1e-9
        assert 0.0 <= stamp <= DURATION, (array.status[0].name, stamp)
        for status in array.status:
            statuses.setdefault(status.name, []).append(status)
    assert set(statuses) == {f'{node}: loop health' for node in KEYS}
    for node, keys in KEYS.items():
        reports = statuses[f'{node}: loop health']
        for status in reports:
            assert {v.key for v in status.values} == keys, node
            assert status.hardware_id != '' and status.message != ''
            # A paced lockstep run, recorded whole, nothing refused: all is well.
            assert status.level == OK or (node == 'recorder' and status.level == WARN), (
                node, status.level, status.message)
        values = {v.key: v.value for v in reports[-1].values}
        if node == 'controller':
            assert values['active_law'] == 'gptsmc' and values['anchored_at_s'] == '0'
            assert float(values['sliding_norm']) >= 0.0
        if node == 'plant':
            steps = [int({v.key: v.value for v in s.values}['steps']) for s in reports]
            assert steps == sorted(steps) and steps[-1] <= round(DURATION / 0.001) + 1
            assert values['mode'] == 'lockstep' and values['missing_torques'] == '0'
        if node == 'viz':
            assert values['every_frame'] == 'True' and values['frames_dropped'] == '0'
    assert main(['bag', 'info', str(folder)]) == 0
    listed = [line for line in capfd.readouterr().out.splitlines() if '/diagnostics' in line]
    assert listed and 'diagnostic_msgs/msg/DiagnosticArray' in listed[0], listed
