"""The playback's pace (`bag.playback_clock`) and the player's pause keys, without DDS."""

import math
import os
import time

from pendulum3d_ros.bag.playback_clock import Lateness, Pace
import pytest

MS = 1_000_000


def test_deadlines_are_absolute_at_the_rate():
    pace = Pace(2.0, first_ns=5_000 * MS, t0_ns=100 * MS)
    assert pace.deadline(5_000 * MS) == 100 * MS
    assert pace.deadline(5_010 * MS) == 105 * MS          # 10 ms of bag time, 5 ms of wall
    assert pace.bag_time(105 * MS) == 5_010 * MS
    assert Pace(math.inf, 0, 7).deadline(10 ** 12) == 7   # as fast as possible: all due now
    with pytest.raises(ValueError, match='rate must be positive'):
        Pace(0.0, 0, 0)


def test_a_pause_shifts_every_later_deadline_and_freezes_the_bag_time():
    pace = Pace(1.0, first_ns=0, t0_ns=0)
    assert pace.toggle(10 * MS) is True and pace.paused
    assert pace.bag_time(30 * MS) == 10 * MS              # frozen while paused
    assert pace.toggle(40 * MS) is False and not pace.paused
    assert pace.deadline(20 * MS) == 50 * MS              # 30 ms later than without the pause
    assert pace.bag_time(50 * MS) == 20 * MS
    assert pace.played_wall_ns(50 * MS) == 20 * MS
    pace.toggle(60 * MS)
    assert pace.played_wall_ns(70 * MS) == 30 * MS        # the open pause left out too


def test_lateness_quantiles_in_ms():
    late = Lateness()
    assert late.summary() == {'late_p50_ms': None, 'late_p99_ms': None, 'late_max_ms': None}
    for value in range(1, 101):
        late.add(value * 10_000)                          # 0.01 ... 1.00 ms
    assert len(late) == 100
    assert late.summary() == pytest.approx(
        {'late_p50_ms': 0.5, 'late_p99_ms': 0.99, 'late_max_ms': 1.0})


def test_space_on_a_terminal_toggles_pause():
    player = pytest.importorskip('pendulum3d_ros.ros.player')
    main, other = os.openpty()
    with open(other, 'rb', buffering=0) as stream:
        keyboard = player.Keyboard(stream=stream)
        assert keyboard.active
        with keyboard:
            os.write(main, b'x x ')
            for _ in range(500):                 # the reading thread takes them (5 s at most)
                if keyboard.presses.qsize() >= 2:
                    break
                time.sleep(0.01)
            assert keyboard.toggles() == 2       # spaces only
            assert keyboard.toggles() == 0
    os.close(main)
    with open(os.devnull, 'rb') as stream:
        assert not player.Keyboard(stream=stream).active
