"""The plant's loop without DDS: every branch, on a clock the test moves."""

import math

from pendulum3d_ros.core.config import load_scenario
from pendulum3d_ros.core.exceptions import BadMessage, ParameterError
from pendulum3d_ros.core.node_param_table import Mode
from pendulum3d_ros.core.plant import step
from pendulum3d_ros.core.run_report import Paced
from pendulum3d_ros.plumbing.plant_loop import (LATENCY_WINDOW, LoopIO, MATCH_GRACE, PlantLoop,
                                                STARTUP_GRACE, STARTUP_RESEND_PERIOD, Throttle)
import pytest

DT_NS = 1_000_000
SCENARIO = load_scenario('upright')
U = (0.5, -0.25, 0.125)


class Clock:
    """Wall seconds the test sets."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


class IO(LoopIO):
    """Keeps what the loop sends and says; the graph answers the test sets."""

    def __init__(self):
        self.states, self.applied, self.said = [], [], []
        self.ready, self.on_graph, self.finished = True, (), 0

    def send_state(self, k, ns, x):
        self.states.append((k, ns, x))

    def send_applied(self, k, ns, u):
        self.applied.append((k, ns, u))

    def subscribers_ready(self):
        return self.ready

    def listeners_on_graph(self):
        return self.on_graph

    def say(self, level, text):
        self.said.append((level, text))

    def loop_finished(self):
        self.finished += 1


def make_loop(mode=Mode.LOCKSTEP, steps=0, **options):
    clock, io = Clock(), IO()
    loop = PlantLoop(SCENARIO.initial_state, SCENARIO.plant, SCENARIO.integrator, DT_NS, steps,
                     mode, io, clock=clock, **options)
    return loop, io, clock


def start(loop, clock):
    """Tick through MATCH_GRACE with the subscribers there: the first state goes out."""
    loop.tick(5.0)
    clock.now += MATCH_GRACE + 0.01
    loop.tick(5.0)
    assert loop.started


def offline(torques):
    """Return the states the offline stepping gives under `torques`, from the scenario's x0."""
    x, states = SCENARIO.initial_state, [SCENARIO.initial_state]
    for k, u in enumerate(torques):
        x = step(k * DT_NS * 1e-9, x, u, DT_NS * 1e-9, SCENARIO.plant, SCENARIO.integrator)
        states.append(x)
    return states


# --- start-up ---------------------------------------------------------------------------------

def test_nothing_goes_out_until_the_subscribers_have_been_there_match_grace():
    loop, io, clock = make_loop()
    io.ready = False
    loop.tick(5.0)
    clock.now += 10.0
    loop.tick(5.0)
    assert io.states == [] and not loop.started
    io.ready = True
    loop.tick(5.0)
    clock.now += MATCH_GRACE / 2
    loop.tick(5.0)
    assert io.states == []
    io.ready = False                     # a reader gone again: the grace starts over
    loop.tick(5.0)
    io.ready = True
    loop.tick(5.0)
    clock.now += MATCH_GRACE * 0.9
    loop.tick(5.0)
    assert io.states == []
    clock.now += MATCH_GRACE
    loop.tick(5.0)
    assert [s[:2] for s in io.states] == [(0, 0)]
    assert ('info', 'subscribers matched: starting') in io.said


def test_the_first_state_is_resent_until_its_torque_and_no_fallback_before_the_grace():
    loop, io, clock = make_loop()
    start(loop, clock)
    for _ in range(int(STARTUP_GRACE / STARTUP_RESEND_PERIOD) - 2):
        clock.now += STARTUP_RESEND_PERIOD + 0.001
        loop.tick(torque_timeout=1.0)      # a timeout shorter than the grace: not applied
    assert {s[1] for s in io.states} == {0} and len(io.states) > 10
    assert loop.stats['timeouts'] == 0 and loop.k == 0
    clock.now += 2 * STARTUP_RESEND_PERIOD + 1.0    # past the grace: the fallback applies
    loop.tick(torque_timeout=1.0)
    assert loop.stats['timeouts'] == 1 and loop.k == 1
    assert io.applied == [(0, 0, (0.0, 0.0, 0.0))]


# --- lockstep ---------------------------------------------------------------------------------

def test_lockstep_steps_with_each_torque_as_the_offline_stepping_does():
    torques = [U, (0.0, 1.0, 0.0), (-2.0, 0.0, 3.0), U]
    loop, io, clock = make_loop(steps=len(torques))
    start(loop, clock)
    for k, u in enumerate(torques):
        loop.torque(k * DT_NS, u)
    expected = offline(torques)
    assert [s[2] for s in io.states] == expected[:-1]      # bit for bit
    assert loop.x == expected[-1]
    assert [a[2] for a in io.applied] == torques
    assert loop.finished and io.finished == 1 and loop.stats['steps'] == 4
    assert loop.max_torque == pytest.approx(math.sqrt(13.0))
    assert any(text.startswith('final: t = 0.004 s, 4 steps') for _, text in io.said)


def test_a_torque_for_a_state_not_waiting_is_stale_and_changes_nothing():
    loop, io, clock = make_loop()
    start(loop, clock)
    loop.torque(0, U)
    for ns in (0, 5 * DT_NS):              # answered already; not yet published
        loop.torque(ns, U)
    assert loop.k == 1 and loop.stats['stale'] == 2 and loop.rejected['stale'] == 2


def test_a_lockstep_torque_that_does_not_come_is_replaced_by_zero_after_the_timeout():
    loop, io, clock = make_loop()
    start(loop, clock)
    loop.torque(0, U)
    clock.now += 2.9
    loop.tick(torque_timeout=3.0)
    assert loop.k == 1 and loop.stats['timeouts'] == 0
    clock.now += 0.2
    loop.tick(torque_timeout=3.0)
    assert loop.k == 2 and loop.stats['timeouts'] == 1
    assert io.applied[-1] == (1, DT_NS, (0.0, 0.0, 0.0))
    assert io.said[-1][0] == 'warning' and 'applying zero torque' in io.said[-1][1]
    assert loop.x == offline([U, (0.0, 0.0, 0.0)])[-1]


def test_the_latency_is_the_wall_time_from_a_state_to_its_torque():
    loop, io, clock = make_loop()
    start(loop, clock)
    clock.now += 0.003
    loop.torque(0, U)
    assert loop.latency.total == 1
    assert loop.latency.percentile(0.5) == pytest.approx(0.003, abs=2e-5)     # one bin


def test_a_state_whose_torque_never_came_within_the_window_counts_as_overflow():
    loop, io, clock = make_loop()
    start(loop, clock)
    clock.now += STARTUP_GRACE
    for _ in range(LATENCY_WINDOW):        # no torque ever: each step times out
        clock.now += 1.1
        loop.tick(torque_timeout=1.0)
    assert loop.stats['timeouts'] == LATENCY_WINDOW and loop.latency.total == 0
    clock.now += 1.1
    loop.tick(torque_timeout=1.0)          # stamp 0 leaves the window unanswered
    assert loop.latency.total == 1 and loop.latency.percentile(0.5) == math.inf


# --- refusals ---------------------------------------------------------------------------------

@pytest.mark.parametrize('mode', list(Mode))
def test_a_torque_larger_than_the_limit_is_refused(mode):
    loop, io, clock = make_loop(mode, torque_limit=1.0)
    start(loop, clock)
    loop.torque(0, (1.0, 1.0, 0.0))
    loop.torque(0, (math.nan, 0.0, 0.0))
    assert loop.k == 0 and loop.rejected == {'too large': 2} and loop.stats['bad'] == 2
    assert io.said[-1] == ('warning', 'ignoring torque: torque |u| = 1.41421 N m exceeds '
                           'torque_limit = 1 N m')
    assert len([s for s in io.said if 'ignoring' in s[1]]) == 1       # throttled: 1 s


def test_a_message_that_is_no_torque_is_counted_by_its_reason():
    loop, io, clock = make_loop()
    loop.refuse(ValueError('undecodable'))
    loop.refuse(BadMessage('stale', 'old'))
    assert loop.rejected == {'malformed': 1, 'stale': 1}
    assert loop.stats['bad'] == 1 and loop.stats['stale'] == 1


def test_real_time_refuses_a_future_and_a_stale_torque():
    loop, io, clock = make_loop(Mode.REALTIME)
    start(loop, clock)
    loop.torque(DT_NS, U)                  # the newest state is at t = 0
    assert loop.rejected == {'future': 1} and loop.newest_torque is None
    loop.torque(0, U)
    loop.torque(0, U)                      # not newer than the one held
    assert loop.rejected == {'future': 1, 'stale': 1} and loop.newest_torque == (0, U)
    assert loop.stats['stale'] == 1 and loop.stats['bad'] == 1


# --- real time --------------------------------------------------------------------------------

def test_real_time_starts_its_clock_with_the_first_torque_and_keeps_absolute_deadlines():
    loop, io, clock = make_loop(Mode.REALTIME)
    start(loop, clock)
    assert loop.run_due() is None          # no clock before the first torque
    loop.torque(0, U)
    t0 = clock.now
    assert loop.deadline == pytest.approx(t0 + 1e-3)
    clock.now = t0 + 0.0004
    assert loop.run_due() == pytest.approx(0.0006)
    assert loop.k == 0
    clock.now = t0 + 0.0035                # three deadlines passed: three steps, no wait
    assert loop.run_due() == pytest.approx(0.0005)
    assert loop.k == 3 and loop.deadline == pytest.approx(t0 + 0.004)
    # Step 0 had its torque (on time); steps 1 and 2 only the one of t = 0 (late).
    assert (loop.stats['on_time'], loop.stats['late'], loop.stats['missing']) == (1, 2, 0)
    assert loop.x == offline([U, U, U])[-1]


def test_real_time_applies_zero_when_the_newest_torque_is_older_than_its_max_age():
    loop, io, clock = make_loop(Mode.REALTIME, torque_max_age_ns=2 * DT_NS)
    start(loop, clock)
    loop.torque(0, U)
    clock.now += 0.0045                     # steps 0..3: on time, late, late, then missing
    loop.run_due()
    assert (loop.stats['on_time'], loop.stats['late'], loop.stats['missing']) == (1, 2, 1)
    assert [a[2] for a in io.applied] == [U, U, U, (0.0, 0.0, 0.0)]


def test_real_time_without_a_torque_starts_after_the_grace_and_counts_missing():
    loop, io, clock = make_loop(Mode.REALTIME)
    start(loop, clock)
    clock.now += STARTUP_GRACE + 0.1
    loop.tick(5.0)
    assert loop.deadline is not None and 'without one' in io.said[-1][1]
    clock.now += 0.00201
    loop.run_due()
    assert loop.stats['missing'] == 2 and loop.stats['steps'] == 2
    figures = loop.counts()
    assert figures['missing'] == 2 and figures['steps_per_s_wall'] > 0
    assert figures['latency_p50_ms'] is None


def test_real_time_says_when_too_few_torques_are_on_time():
    loop, io, clock = make_loop(Mode.REALTIME)
    start(loop, clock)
    loop.torque(0, U)
    clock.now += 0.2005                     # 200 steps with one torque: 1 on time
    loop.run_due()
    loop.report()
    assert io.said[-1][0] == 'warning' and 'only 0.5% of the steps' in io.said[-1][1]


def test_rate_in_real_time_is_refused():
    with pytest.raises(ParameterError, match='rate 2 paces lockstep; realtime runs'):
        make_loop(Mode.REALTIME, rate=2.0)


# --- back-pressure and pacing -----------------------------------------------------------------

def test_a_slow_listener_holds_the_next_state_and_its_progress_releases_it():
    loop, io, clock = make_loop(listener_window=2)
    loop.progress('/recorder', 0)
    start(loop, clock)
    for k in range(2):
        loop.torque(k * DT_NS, U)
    loop.torque(2 * DT_NS, U)               # step 3 is 3 steps ahead of the listener: held
    assert loop.k == 3 and loop.held_since is not None and len(io.states) == 3
    assert loop.stats['held'] == 1
    clock.now += 0.25
    loop.progress('/recorder', DT_NS)
    assert loop.held_since is None and io.states[-1][1] == 3 * DT_NS
    assert loop.stats['held_s'] == pytest.approx(0.25)


def test_a_held_loop_forgets_a_listener_gone_from_the_graph_and_names_the_slowest():
    loop, io, clock = make_loop(listener_window=1)
    loop.progress('/recorder', 0)
    loop.progress('/monitor', 0)
    start(loop, clock)
    io.on_graph = {'/recorder', '/monitor'}
    loop.torque(0, U)
    loop.torque(DT_NS, U)
    assert loop.held_since is not None
    clock.now += 1.5
    loop.tick(5.0)
    assert io.said[-1] == ('info', 'waiting for /recorder: it holds the loop up to t = 0.000 '
                           's, the loop is at t = 0.002 s (held 1.5 s)')
    loop.progress('/monitor', 5 * DT_NS)
    io.on_graph = {'/monitor'}
    clock.now += 1.1
    loop.tick(5.0)
    assert ('warning', 'listener /recorder left: no longer waiting for it') in io.said
    assert loop.held_since is None and io.states[-1][1] == 2 * DT_NS


def test_paced_lockstep_publishes_each_state_at_its_deadline():
    loop, io, clock = make_loop(rate=0.5)   # 2 ms of wall time per 1 ms step
    start(loop, clock)
    loop.torque(0, U)                      # the schedule starts at step 1, now
    assert io.states[-1][1] == DT_NS
    t1 = clock.now
    loop.torque(DT_NS, U)
    assert loop.paced_until == pytest.approx(t1 + 0.002) and io.states[-1][1] == DT_NS
    clock.now = t1 + 0.0015
    assert loop.run_due() == pytest.approx(0.0005) and len(io.states) == 2
    clock.now = t1 + 0.002
    assert loop.run_due() is None and io.states[-1][1] == 2 * DT_NS
    assert loop.x == offline([U, U])[-1]
    assert loop.counts()['paced'] == Paced(rate=0.5, fell_behind=0, lost_s=0.0)


def test_the_final_report_before_the_start_is_silent_and_figures_say_what_ran():
    loop, io, clock = make_loop()
    loop.report(final=True)
    assert io.said == []
    loop.report()
    loop.report()                          # throttled: said once in 5 s
    assert io.said == [('info', 'waiting for subscribers (controller, recorder, ...)')]
    figures = loop.counts()
    assert figures['last_state_ns'] == -1 and figures['steps'] == 0 and figures['state_finite']


def test_a_throttle_lets_one_message_per_key_and_period():
    throttle = Throttle()
    assert throttle.allows('a', 1.0, 0.0) and not throttle.allows('a', 1.0, 0.5)
    assert throttle.allows('b', 1.0, 0.5) and throttle.allows('a', 1.0, 1.0)


def test_the_loop_health_says_its_rate_and_warns_of_missing_and_late_torques():
    loop, io, clock = make_loop()
    assert loop.health()[:2] == ('OK', 'waiting for subscribers')
    start(loop, clock)
    clock.now += 1.0
    loop.health()                           # the look the next rate is measured from
    for k in range(4):
        loop.torque(k * DT_NS, U)
    clock.now += 0.5
    level, _, figures = loop.health()
    assert level == 'OK' and figures['steps'] == 4 and figures['rate_steps_per_s'] == 8.0
    clock.now += 3.1
    loop.tick(torque_timeout=3.0)           # zero torque applied: said as a warning
    assert loop.health()[0] == 'WARN' and loop.health()[2]['timeouts'] == 1
    realtime, _, clock = make_loop(Mode.REALTIME)
    start(realtime, clock)
    realtime.torque(0, U)
    clock.now += 0.2005                     # 200 steps with one torque: 1 on time
    realtime.run_due()
    level, message, figures = realtime.health()
    assert level == 'WARN' and figures['on_time_fraction'] < 0.01, message
