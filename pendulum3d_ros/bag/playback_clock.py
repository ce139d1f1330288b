"""
The pace of a playback: when each recorded message is due, with pauses; ROS-free.

A message logged at ``log_time`` is due at the absolute wall deadline
``t0 + (log_time - first) / rate`` plus the time spent paused, on the monotonic clock in ns:
deadlines are absolute, so a late message makes the next one no later (no drift). The bag's
time at a wall instant (what ``--clock`` publishes) is the inverse, frozen while paused.
`Lateness` keeps how late each message went out against its deadline.
"""

from __future__ import annotations

from array import array
import math
from typing import Optional

#: /clock rate [Hz] of ``bag play --clock`` without a value (rosbag2's default).
CLOCK_HZ = 40.0


class Pace:
    """Deadlines of a playback at `rate` times the recorded pace, started at wall `t0_ns`."""

    def __init__(self, rate: float, first_ns: int, t0_ns: int):
        if not rate > 0:
            raise ValueError(f'rate must be positive, not {rate}')
        self.rate = rate                  # math.inf: every message due at once
        self.first_ns = first_ns
        self.t0_ns = t0_ns
        self.paused_ns = 0                # wall time spent paused, before the current pause
        self.paused_since: Optional[int] = None

    @property
    def paused(self) -> bool:
        """Tell whether the playback is paused."""
        return self.paused_since is not None

    def toggle(self, now_ns: int) -> bool:
        """Pause, or resume, at wall `now_ns`; return True when now paused."""
        if self.paused_since is None:
            self.paused_since = now_ns
            return True
        self.paused_ns += now_ns - self.paused_since
        self.paused_since = None
        return False

    def deadline(self, log_time: int) -> int:
        """Return the wall time (ns) a message logged at `log_time` is due (not while paused)."""
        if math.isinf(self.rate):
            return self.t0_ns + self.paused_ns
        return self.t0_ns + self.paused_ns + round((log_time - self.first_ns) / self.rate)

    def bag_time(self, now_ns: int) -> int:
        """Return the bag's log time at wall `now_ns` (frozen at the pause while paused)."""
        if self.paused_since is not None:
            now_ns = self.paused_since
        return self.first_ns + round((now_ns - self.t0_ns - self.paused_ns) * self.rate)

    def played_wall_ns(self, now_ns: int) -> int:
        """Return the wall time played so far, pauses left out."""
        paused = self.paused_ns + (now_ns - self.paused_since if self.paused else 0)
        return now_ns - self.t0_ns - paused


class Lateness:
    """How late each message went out against its deadline, ns (negative: early)."""

    def __init__(self):
        self.values = array('q')

    def add(self, late_ns: int) -> None:
        """Record one message's lateness."""
        self.values.append(late_ns)

    def __len__(self) -> int:
        return len(self.values)

    def quantile(self, q: float) -> Optional[float]:
        """Return the q quantile in ms (nearest rank), None without a message."""
        if not self.values:
            return None
        ordered = sorted(self.values)
        rank = min(len(ordered) - 1, max(0, math.ceil(q * len(ordered)) - 1))
        return ordered[rank] * 1e-6

    def summary(self) -> dict:
        """Return p50, p99 and max lateness in ms (None without a message)."""
        worst = max(self.values) * 1e-6 if self.values else None
        return {'late_p50_ms': self.quantile(0.5), 'late_p99_ms': self.quantile(0.99),
                'late_max_ms': worst}
