"""
The run summary (the metric keys of `pendulum3d simulate --json`), computed sample by sample.

One `RunSummary` is fed every control step's (t, x1, s, u) in time order by whoever has them:
the offline simulator, the `run` monitor over DDS and `bag metrics` reading a recording. It
keeps a fixed handful of numbers, so a run of any length summarizes in constant memory.
`StampJoin` pairs x1, s and u that arrive on separate topics, keyed by their stamp.
"""

from __future__ import annotations

import heapq
import math
from typing import Dict, Optional, Sequence

from pendulum3d_ros.core.vec3 import norm, sub, Vec

#: The keys `RunSummary.metrics` returns, in the order of `simulate --json`.
METRIC_KEYS = ('settling_time_s', 'attitude_error_at_tc', 'final_attitude_error',
               'max_sliding_norm', 'peak_torque_norm', 'overshoot_pct',
               'torque_tv_after_settle')

#: The keys of a run's whole summary (`simulate --json`, `run --json`, `bag metrics`).
SUMMARY_KEYS = ('scenario', 'controller', 'integrator', 'dt', 'duration', 'steps',
                'wall_time_s') + METRIC_KEYS

# Initial x1 components smaller than this are left out of the overshoot (no sign to keep).
OVERSHOOT_MIN_INITIAL = 1e-6


class RunSummary:
    """
    Streaming summary of one closed-loop run.

    - settling_time_s: the earliest sample time after which |x1| stays below `settle_tol` to
      the end (None if the last sample is not below it);
    - attitude_error_at_tc: |x1| at the first sample at or after T_c (None if none);
    - final_attitude_error: |x1| of the last sample;
    - max_sliding_norm, peak_torque_norm: max |s|, max |u|;
    - overshoot_pct: the largest excursion of an x1 component past zero, against its initial
      sign, in % of its initial magnitude (components below 1e-6 at the start left out);
    - torque_tv_after_settle: the torque's total variation per second once settled,
      sum |u_{k+1} - u_k| over t_k >= settling time, divided by the time it spans [N m/s]
      (None if not settled, or settled at the last sample).
    """

    def __init__(self, T_c: float, settle_tol: float = 1e-3):
        self.T_c, self.settle_tol = T_c, settle_tol
        self.steps = 0
        self._t_end = 0.0
        self._x1_end = 0.0
        self._at_tc: Optional[float] = None
        self._max_s = 0.0
        self._max_u = 0.0
        self._x1_first: Optional[Vec] = None
        self._excursion = [-math.inf, -math.inf, -math.inf]
        self._u_prev: Optional[Vec] = None
        self._tv = 0.0                   # sum |u_{k+1} - u_k| up to the newest sample
        self._settle: Optional[tuple] = None     # (t, tv) of the sample after the last above
        self._settle_next = True         # the next sample is a settling candidate

    def add(self, t: float, x1: Vec, s: Vec, u: Vec) -> None:
        """Take the control step at t (samples must come in time order)."""
        if self._u_prev is not None:
            self._tv += norm(sub(u, self._u_prev))
        self._u_prev = u
        e = norm(x1)
        if self._settle_next:
            self._settle = (t, self._tv)
        self._settle_next = e >= self.settle_tol
        if self._settle_next:
            self._settle = None
        if self._at_tc is None and t >= self.T_c - 1e-12:
            self._at_tc = e
        if self._x1_first is None:
            self._x1_first = x1
        for i in range(3):
            initial = self._x1_first[i]
            if abs(initial) >= OVERSHOOT_MIN_INITIAL:
                self._excursion[i] = max(self._excursion[i], -math.copysign(1.0, initial) * x1[i])
        self._max_s = max(self._max_s, norm(s))
        self._max_u = max(self._max_u, norm(u))
        self._t_end, self._x1_end = t, e
        self.steps += 1

    def metrics(self) -> dict:
        """Return the `METRIC_KEYS`; ValueError before the first sample."""
        if not self.steps:
            raise ValueError('no control step was summarized')
        overshoot = 0.0
        for i in range(3):
            initial = abs(self._x1_first[i])
            if initial >= OVERSHOOT_MIN_INITIAL:
                overshoot = max(overshoot, 100.0 * self._excursion[i] / initial)
        settled = self._settle
        tv = None
        if settled is not None and self._t_end > settled[0]:
            tv = (self._tv - settled[1]) / (self._t_end - settled[0])
        return {
            'settling_time_s': None if settled is None else settled[0],
            'attitude_error_at_tc': self._at_tc,
            'final_attitude_error': self._x1_end,
            'max_sliding_norm': self._max_s,
            'peak_torque_norm': self._max_u,
            'overshoot_pct': overshoot,
            'torque_tv_after_settle': tv,
        }

    def summary(self, *, scenario, controller, integrator, dt, duration, wall_time_s) -> dict:
        """Return the run's `SUMMARY_KEYS`: its description, its step count, `metrics()`."""
        return {'scenario': scenario, 'controller': controller, 'integrator': integrator,
                'dt': dt, 'duration': duration, 'steps': self.steps, 'wall_time_s': wall_time_s,
                **self.metrics()}


def summarize_series(t: Sequence[float], x1: Sequence, s: Sequence, u: Sequence, T_c: float,
                     settle_tol: float = 1e-3) -> dict:
    """Return the `METRIC_KEYS` of whole series (a `RunSummary` fed every sample)."""
    summary = RunSummary(T_c, settle_tol)
    for sample in zip(t, x1, s, u):
        summary.add(*sample)
    return summary.metrics()


class StampJoin:
    """
    Joins x1, s and u that arrive on separate topics into control steps, in stamp order.

    Each topic delivers its samples in stamp order, so a stamp is complete once all three are
    in, and every older stamp that is still incomplete lost one of its samples (it is dropped
    and counted, as a step without all three does not count). Memory is bounded by the
    distance between the topics, not by the run; so is the work per sample, O(log) of it (the
    pending stamps in a heap: a scan of them all made a reader that fell behind slower still,
    and the run monitor took half a core in a soak).
    """

    PARTS = ('x1', 's', 'u')

    def __init__(self, summary: RunSummary):
        self.summary = summary
        self.dropped = 0
        self._pending: Dict[int, dict] = {}
        self._stamps: list = []          # heap of the pending stamps
        self.newest = -1

    def add(self, part: str, ns: int, value: Vec) -> None:
        """Take one sample of `part` ('x1', 's' or 'u') stamped `ns`."""
        if ns <= self.newest:
            return                       # a re-sent sample of a step already counted
        sample = self._pending.get(ns)
        if sample is None:
            sample = self._pending[ns] = {}
            heapq.heappush(self._stamps, ns)
        sample[part] = value
        if len(sample) < 3:
            return
        while self._stamps[0] < ns:      # older and incomplete: a sample was lost
            del self._pending[heapq.heappop(self._stamps)]
            self.dropped += 1
        heapq.heappop(self._stamps)
        del self._pending[ns]
        self.newest = ns
        self.summary.add(ns * 1e-9, sample['x1'], sample['s'], sample['u'])


class LatencyHistogram:
    """
    Latencies in fixed bins (`bin_s` wide up to `limit_s`, then one overflow bin).

    Percentiles of any number of samples in constant memory, exact to one bin: a percentile
    is reported as the upper edge of the bin it falls in (`limit_s` and above: infinity).
    """

    def __init__(self, bin_s: float = 1e-5, limit_s: float = 1.0):
        self.bin_s = bin_s
        self.counts = [0] * (int(round(limit_s / bin_s)) + 1)
        self.total = 0

    def add(self, seconds: float) -> None:
        """Count one latency [s] (infinity, or anything past the limit, in the overflow bin)."""
        last = len(self.counts) - 1
        index = last if not seconds < last * self.bin_s else max(int(seconds / self.bin_s), 0)
        self.counts[index] += 1
        self.total += 1

    def percentile(self, fraction: float) -> Optional[float]:
        """Return the latency [s] at or below which `fraction` of the samples lie (None: none)."""
        if not self.total:
            return None
        rank = max(math.ceil(fraction * self.total), 1)
        seen = 0
        for index, count in enumerate(self.counts):
            seen += count
            if seen >= rank:
                return math.inf if index == len(self.counts) - 1 else (index + 1) * self.bin_s
        return math.inf
