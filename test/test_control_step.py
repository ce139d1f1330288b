"""ControlStep's bounded tables: what a full table drops."""

from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.control_step import ControlStep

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
