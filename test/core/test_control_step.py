"""ControlStep's bounded tables: what a full table drops."""

from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.control_step import ControlStep
from pendulum3d_ros.core.error_dynamics import Command

STATE = ((0.0, 0.0, 0.1), (0.0, 0.0, 0.0))


def make_step(max_waiting):
    scenario = load_scenario('upright')
    return ControlStep(scenario.controller, scenario.plant, max_waiting=max_waiting)


def test_a_full_table_drops_the_entry_farthest_in_time_from_the_newcomer():
    step = make_step(max_waiting=3)
    for ns in (10, 20, 30):                 # states waiting for their commands
        assert step.add_state(ns, *STATE) == []
    step.add_state(10**12, *STATE)          # a far-future stamp: the oldest real one goes
    assert sorted(step.states) == [20, 30, 10**12] and step.dropped_states == 1
    step.add_state(40, *STATE)              # the next real state: the far-future one goes
    assert sorted(step.states) == [20, 30, 40] and step.dropped_states == 2
    step.add_state(5, *STATE)               # an old one: farthest from it is the newest
    assert sorted(step.states) == [5, 20, 30] and step.dropped_states == 3


def test_only_a_change_of_the_running_law_or_its_gains_re_anchors_it():
    step = make_step(max_waiting=10)
    command = Command((0.0, 0.0, 0.0))
    dt_ns = 1_000_000
    running = step.config

    def answer(k):
        step.add_command(k * dt_ns, command)
        return step.add_state(k * dt_ns, *STATE)[0]

    first = answer(0)
    assert first.switched_to is None and first.output.s == (0.0, 0.0, 0.0)   # anchored at t0
    assert answer(1).output.s != (0.0, 0.0, 0.0)
    # The same values, and another law's gain only: the law runs on, not re-anchored.
    assert not step.request(running.with_values({'controller': 'gptsmc', 'gptsmc.T_c': 4.0}))
    assert running.gptsmc.T_c == 4.0
    assert not step.request(step.target().with_values({'gsmc.c': 2.5}))
    for k in (2, 3):
        later = answer(k)
        assert later.switched_to is None and later.output.s != (0.0, 0.0, 0.0)
    assert step.config.gsmc.c == 2.5 and step.config.kind == running.kind   # kept for later
    # A change and its undoing before the next step: nothing changed, nothing re-anchors.
    assert step.request(step.target().with_values({'controller': 'gsmc'}))
    assert not step.request(step.target().with_values({'controller': 'gptsmc'}))
    assert answer(4).switched_to is None
    # A new value of an active law's gain, and a new active law: re-anchored at the next step.
    for k, (values, kind) in enumerate((({'gptsmc.T_c': 5.0}, 'gptsmc'),
                                        ({'controller': 'gsmc'}, 'gsmc')), start=5):
        assert step.request(step.target().with_values(values))
        switched = answer(k)
        assert switched.switched_to.kind.value == kind
        assert switched.output.s == (0.0, 0.0, 0.0)
    assert step.law.gains.c == 2.5          # the gain set while gsmc was not running
