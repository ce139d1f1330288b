"""The paced-lockstep deadlines (plumbing.lockstep_pacer) without ROS: arithmetic on wall times."""

from pendulum3d_ros.plumbing.lockstep_pacer import CATCH_UP, Pacer
import pytest

DT_NS = 1_000_000       # 1 ms


def test_the_first_step_starts_the_schedule_and_the_rest_are_absolute():
    pacer = Pacer(1.0, DT_NS)
    assert pacer.deadline(5) is None
    assert pacer.due(1, 100.0) == 100.0
    assert pacer.due(2, 100.0) == pytest.approx(100.001)
    # Each state ready early waits for its own deadline, counted from the first step, not
    # from when the previous one went out: late wake-ups do not add up.
    assert pacer.due(3, 100.0015) == pytest.approx(100.002)
    assert pacer.due(1001, 100.3) == pytest.approx(101.0)
    assert pacer.fell_behind == 0 and pacer.lost_s == 0.0


@pytest.mark.parametrize('rate', [0.25, 1.0, 2.0, 10.0])
def test_the_rate_divides_the_wall_time_per_step(rate):
    pacer = Pacer(rate, DT_NS)
    pacer.due(0, 0.0)
    assert pacer.due(1000, 0.0) == pytest.approx(1.0 / rate)


def test_a_late_step_within_the_catch_up_goes_at_once_and_the_schedule_holds():
    pacer = Pacer(1.0, DT_NS)
    pacer.due(0, 0.0)
    late = 0.010 + CATCH_UP / 2
    assert pacer.due(10, late) == late                  # behind: now, no wait
    assert pacer.due(11, late) == late                  # still behind: at once
    assert pacer.due(200, late) == pytest.approx(0.2)   # the old schedule again
    assert pacer.fell_behind == 0


def test_a_step_further_behind_restarts_the_schedule_instead_of_bursting():
    pacer = Pacer(1.0, DT_NS)
    pacer.due(0, 0.0)
    stalled = 0.010 + CATCH_UP + 0.5                    # a half-second stall at step 10
    assert pacer.due(10, stalled) == stalled
    assert pacer.fell_behind == 1
    assert pacer.lost_s == pytest.approx(CATCH_UP + 0.5)
    # The next steps are paced from the stall on, not run at full speed to make up for it.
    assert pacer.due(11, stalled) == pytest.approx(stalled + 0.001)
    assert pacer.due(110, stalled) == pytest.approx(stalled + 0.1)


def test_sim_time_never_runs_ahead_of_rate_times_wall_time():
    """Whatever the lateness, step k goes out no earlier than the first + k dt / rate."""
    rate, pacer = 2.0, Pacer(2.0, DT_NS)
    now, start = 5.0, 5.0
    for k in range(3000):
        # A loop that steps in a third of the paced time, stalled now and then.
        now += 0.25 if k % 700 == 699 else 0.5e-3 / rate / 3
        now = max(now, pacer.due(k, now))
        assert k * DT_NS * 1e-9 <= rate * (now - start) + 1e-12
    assert pacer.fell_behind == 4


def test_a_rate_must_be_positive():
    with pytest.raises(ValueError, match='rate must be > 0'):
        Pacer(0.0, DT_NS)
