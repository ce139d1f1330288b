"""
The recorded 3D view: complete from the bag's first instant, every frame, the same twice.

Two recordings of one 5 s lockstep run with the viz node, beside three busy processes (more
runnable processes than the machine has cores): each bag holds exactly one marker frame and
one transform per 1/rate of sim time (50 Hz: 250), stamped k / rate, the first of each at the
bag's first instant; the two bags hold the same frames, byte for byte.
"""

import struct

from helpers.processes import busy_processes
from pendulum3d_ros import bag
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.ros.launch import run_closed_loop


DURATION = 5.0
RATE = 50.0                    # the viz node's default rate [Hz of sim time]
VIEW = ('/viz/markers', '/viz/body')


def stamp_ns(message) -> int:
    """Return the header stamp of a TransformStamped, or of a MarkerArray's first marker."""
    offset = 8 if message.topic == '/viz/markers' else 4     # past the sequence's length
    sec, nanosec = struct.unpack_from('<iI', message.data, offset)
    return sec * 1_000_000_000 + nanosec


def recorded_view(folder, domain_id):
    outcome = run_closed_loop(RunSpec('upright', duration=DURATION, record=str(folder), viz=True,
                                      domain=domain_id, logs=str(folder.parent)),
                              progress=False)
    assert not outcome.messages, outcome.messages
    messages = list(bag.read_messages(folder))
    start = min(m.log_time for m in messages)
    return start, {topic: [m for m in messages if m.topic == topic] for topic in VIEW}


def test_a_lockstep_recording_holds_every_view_frame_from_its_first_instant(
        domain_id, tmp_path):
    period_ns = round(1e9 / RATE)
    due = [k * period_ns for k in range(round(DURATION * RATE))]
    bags = []
    with busy_processes(3):
        for name in ('first', 'second'):
            (tmp_path / name).mkdir()
            bags.append(recorded_view(tmp_path / name / 'bag', domain_id))
    for start, view in bags:
        for topic in VIEW:
            frames = view[topic]
            assert [stamp_ns(m) for m in frames] == due, topic
            assert frames[0].log_time == start, f'{topic} from {frames[0].log_time} ns'
    (_, first), (_, second) = bags
    for topic in VIEW:
        assert [m.data for m in first[topic]] == [m.data for m in second[topic]], topic
