"""
Paced lockstep: sim time held to at most `rate` x wall time (Gazebo's real-time factor).

The lockstep plant asks `Pacer.due(k, now)` when the state of step k is ready (its torque has
come, the listeners allow it) and publishes it once the wall clock reaches the answer. The
deadlines are absolute, t_base + (k - k_base) dt / rate, so the few microseconds each wake-up
is late do not add up into a slower run: a step that is late by less than `catch_up` is
published at once and the next ones are due on the old schedule, which the loop (faster than
the rate) regains within a few steps. A loop that has fallen further behind (load, a listener
holding it) is not made to burst through the backlog at full speed, which a person watching
would see as a fast-forward: the schedule starts again from that step (`fell_behind`, and the
wall time lost, `lost_s`). Either way sim time never runs ahead of `rate` x the wall time since
the first step, and the trajectory does not depend on any of it: lockstep waits for every
torque whatever the pace.
"""

from __future__ import annotations

from typing import Optional, Tuple

from pendulum3d_ros.core.run_report import Paced

#: [s] wall: a step later than this against the schedule restarts it instead of catching up.
CATCH_UP = 0.1


class Pacer:
    """The wall-clock deadlines of paced lockstep (see the module docstring)."""

    def __init__(self, rate: float, dt_ns: int, catch_up: float = CATCH_UP):
        if not rate > 0.0:
            raise ValueError(f'rate must be > 0, not {rate}')
        self.rate, self.catch_up = rate, catch_up
        self.step_s = dt_ns * 1e-9 / rate        # wall seconds per step at the rate
        self.base: Optional[Tuple[float, int]] = None   # (wall time, step) of the schedule
        self.fell_behind = 0                     # restarts of the schedule
        self.lost_s = 0.0                        # wall time the restarts gave up [s]

    def deadline(self, k: int) -> Optional[float]:
        """Return the wall time step k is due at on the current schedule (None: none yet)."""
        if self.base is None:
            return None
        wall, k0 = self.base
        return wall + (k - k0) * self.step_s

    def due(self, k: int, now: float) -> float:
        """
        Return the wall time the state of step k may be published at (`now` or later).

        The first call starts the schedule at (now, k); a step later than `catch_up` behind
        it restarts the schedule at (now, k).
        """
        deadline = self.deadline(k)
        if deadline is None:
            self.base = (now, k)
            return now
        if now - deadline > self.catch_up:
            self.fell_behind += 1
            self.lost_s += now - deadline
            self.base = (now, k)
            return now
        return max(deadline, now)

    def report(self) -> Paced:
        """Return the pacing figures of the final report."""
        return Paced(self.rate, self.fell_behind, self.lost_s)
