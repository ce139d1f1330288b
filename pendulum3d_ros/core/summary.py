"""
The run summary (the metric keys of `pendulum3d simulate --json`), computed sample by sample.

One `RunSummary` is fed every control step's (t, x1, s, u) in time order by whoever has them:
the offline simulator, the controller node over DDS (its answers, for `pendulum3d run`) and
`bag metrics` reading a recording. It keeps a fixed handful of numbers, so a run of any length
summarizes in constant memory; its `figures()` (`run_report.Figures`) are those a node sends
and `summary_of` completes into the run's `RunReport`.
`StampJoin` pairs x1, s and u that arrive on separate topics, keyed by their stamp, and counts
the steps it could not join and why (`unjoined`). `controller` names the law a run started with,
`laws` every law and the sim time it took over from.
"""

from __future__ import annotations

from collections import Counter
import heapq
import math
import time
from typing import Callable, Dict, Iterable, List, Optional, Tuple

from pendulum3d_ros.core.run_report import AnswerReport, Description, Figures, Metrics, RunReport
# The keys of the report record, read from here too.
from pendulum3d_ros.core.vec3 import dot, FloatMath, sub, Vec, ZERO

#: |x1| below which a run counts as settled, unless told otherwise: every run's default (the
#: controller's `settle_tol` parameter, RunSpec, the offline commands, the studies).
SETTLE_TOL = 1e-3


#: Why a state of the plant has no step in the summary (the reasons of `StampJoin.unjoined`;
#: 'no x1', 'no torque', 'no x1, s', ... name the parts a step lost).
UNJOINED_WHY = {
    'no answer': 'the controller answered a newer state (in real time it takes the newest; '
                 'the plant held the previous torque), or the run stopped first',
    'lost': 'lost on the way (the reader fell further behind than the publishers keep)',
    'in flight': 'not all of it had come when the run ended',
}
_PART_NAMES = {'x1': 'x1', 's': 's', 'u': 'torque'}

# Initial x1 components smaller than this are left out of the overshoot (no sign to keep).
OVERSHOOT_MIN_INITIAL = 1e-6


class RunSummary:
    """
    Streaming summary of one closed-loop run, or (xp = `batch.ArrayMath`) of N at once.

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

    Given batch samples (vectors of arrays of N, `vec3`) it keeps every number per trajectory
    and `metric_values` returns them with NaN for None; the branches are `xp.where`, so both
    entries are this one code.
    """

    def __init__(self, T_c: float, settle_tol: float = SETTLE_TOL, xp=FloatMath):
        self.T_c, self.settle_tol, self.xp = T_c, settle_tol, xp
        self.steps = 0
        self._t_end = 0.0
        self._x1_end = 0.0
        self._at_tc = None
        self._max_s = 0.0
        self._max_u = 0.0
        self._x1_first: Optional[Vec] = None
        self._against: Vec = ZERO        # -sign of each initial x1 component
        self._excursion = (-math.inf, -math.inf, -math.inf)
        self._u_prev: Optional[Vec] = None
        self._tv = 0.0                   # sum |u_{k+1} - u_k| up to the newest sample
        self._settle_t = math.nan        # (t, tv) of the sample after the last above; NaN:
        self._settle_tv = 0.0            # the newest sample is above
        self._settle_next = True         # the next sample is a settling candidate

    def add(self, t: float, x1: Vec, s: Vec, u: Vec) -> None:
        """Take the control step at t (samples must come in time order)."""
        xp = self.xp
        if self._u_prev is not None:
            du = sub(u, self._u_prev)
            self._tv = self._tv + xp.sqrt(dot(du, du))
        self._u_prev = u
        e = xp.sqrt(dot(x1, x1))
        self._settle_t = xp.where(self._settle_next, t, self._settle_t)
        self._settle_tv = xp.where(self._settle_next, self._tv, self._settle_tv)
        self._settle_next = e >= self.settle_tol
        self._settle_t = xp.where(self._settle_next, math.nan, self._settle_t)
        if self._at_tc is None and t >= self.T_c - 1e-12:
            self._at_tc = e
        if self._x1_first is None:
            self._x1_first = x1
            self._against = tuple(-xp.copysign(1.0, c) for c in x1)
        (m0, m1, m2), (a0, a1, a2) = self._excursion, self._against
        self._excursion = (xp.maximum(m0, a0 * x1[0]), xp.maximum(m1, a1 * x1[1]),
                           xp.maximum(m2, a2 * x1[2]))
        self._max_s = xp.maximum(self._max_s, xp.sqrt(dot(s, s)))
        self._max_u = xp.maximum(self._max_u, xp.sqrt(dot(u, u)))
        self._t_end, self._x1_end = t, e
        self.steps += 1

    def metric_values(self) -> dict:
        """
        Return the metrics (`run_report.Metrics`' fields), NaN where undefined: floats or arrays.

        (T_c past the end leaves attitude_error_at_tc one NaN for the whole batch.) ValueError
        before the first sample.
        """
        if not self.steps:
            raise ValueError('no control step was summarized')
        xp = self.xp
        overshoot = 0.0
        for excursion, initial in zip(self._excursion, self._x1_first):
            initial = xp.fabs(initial)
            counted = initial >= OVERSHOOT_MIN_INITIAL
            overshoot = xp.maximum(overshoot, xp.where(
                counted, 100.0 * excursion / xp.where(counted, initial, 1.0), 0.0))
        defined = self._settle_t < self._t_end
        span = xp.where(defined, self._t_end - self._settle_t, 1.0)
        return {
            'settling_time_s': self._settle_t,
            'attitude_error_at_tc': math.nan if self._at_tc is None else self._at_tc,
            'final_attitude_error': self._x1_end,
            'max_sliding_norm': self._max_s,
            'peak_torque_norm': self._max_u,
            'overshoot_pct': overshoot,
            'torque_tv_after_settle': xp.where(defined, (self._tv - self._settle_tv) / span,
                                               math.nan),
        }

    def metrics(self) -> dict:
        """Return the `run_report.Metrics` fields of a run fed floats, None where undefined."""
        return {key: None if math.isnan(value) else value
                for key, value in self.metric_values().items()}

    def summary(self, description: Description, wall_time_s: float,
                laws: Optional[List[dict]] = None, unjoined: Optional[dict] = None) -> RunReport:
        """Return the run's report: its description, its step count, `metrics()`."""
        return summary_of(self.figures(), description, wall_time_s, laws, unjoined)

    def figures(self) -> Figures:
        """Return what `summary_of` needs of the samples: the steps and `metrics()`."""
        return Figures(self.steps, Metrics(**self.metrics()))


def summary_of(figures: Figures, description: Description, wall_time_s: float,
               laws: Optional[List[dict]] = None, unjoined: Optional[dict] = None) -> RunReport:
    """
    Return a run's report from `RunSummary.figures()` (kept here or sent by a node).

    `laws` defaults to the description's controller from 0 s; `unjoined`
    (`StampJoin.unjoined`) to none.
    """
    controller = description.controller
    if laws is None:
        laws = [] if controller is None else law_list([(0, controller)])
    if unjoined is None:
        unjoined = unjoined_steps(None, {})
    return RunReport(description, laws, figures.steps, unjoined, wall_time_s, figures.metrics)


class AnswerSummary:
    """
    A controller's `RunSummary` of the steps it answered, with their stamps and wall times.

    Each answer counts once, in stamp order (one re-sent, or older than the newest, not again).
    `report()` is what the controller sends and writes in its final report (`AnswerReport`):
    the newest stamp, the wall time from its first to its newest answer, its figures.
    """

    def __init__(self, summary: RunSummary, clock: Callable[[], float] = time.monotonic):
        self.summary, self.clock = summary, clock
        self.newest_ns = -1
        self._wall = (0.0, 0.0)      # monotonic [s] of the first and the newest answer

    def add(self, ns: int, x1: Vec, s: Vec, u: Vec) -> None:
        """Take the answer to the state stamped `ns`."""
        if ns <= self.newest_ns:
            return
        now = self.clock()
        self._wall = (self._wall[0] if self.summary.steps else now, now)
        self.newest_ns = ns
        self.summary.add(ns * 1e-9, x1, s, u)

    def report(self) -> Optional[AnswerReport]:
        """Return the answers' `AnswerReport`; None before a step."""
        if not self.summary.steps:
            return None
        return AnswerReport(self.newest_ns, self._wall[1] - self._wall[0],
                            self.summary.figures())


def law_list(anchors: Iterable[Tuple[int, str]]) -> List[dict]:
    """
    Return the `laws` of a summary from (stamp ns, law name) in time order.

    Each entry is {'controller': name, 'from_s': t}; a name equal to the law in use (a gain
    change, re-anchored but the same law) is left out. A time may be None (not known).
    """
    laws = []
    for ns, name in anchors:
        if not laws or laws[-1]['controller'] != name:
            laws.append({'controller': name, 'from_s': None if ns is None else ns / 1e9})
    return laws


def unjoined_steps(plant_steps: Optional[int], reasons: Dict[str, int]) -> dict:
    """Return a summary's `unjoined`: the plant's state count, counts and why by reason."""
    return {'plant_steps': plant_steps, 'reasons': reasons,
            'why': {r: UNJOINED_WHY.get(r, UNJOINED_WHY['lost']) for r in reasons}}


def format_laws(laws: List[dict]) -> str:
    """Return 'gptsmc from 0 s, gsmc from 0.731 s'."""
    return ', '.join(f'{law["controller"]} from '
                     + ('?' if law['from_s'] is None else f'{law["from_s"]:.6g} s')
                     for law in laws)


def explain_unjoined(unjoined: dict, steps: int) -> List[str]:
    """Return lines on the plant's states without a step in the summary (none: [])."""
    reasons = unjoined.get('reasons') or {}
    if not reasons:
        return []
    total = sum(reasons.values())
    plant = unjoined.get('plant_steps')
    head = (f'{total} of {plant} plant states not in the {steps} steps'
            if plant is not None else f'{total} steps with a part missing')
    why = unjoined.get('why') or {}
    return [head + ':'] + [f'{count} {reason}: {why.get(reason, UNJOINED_WHY["lost"])}'
                           for reason, count in reasons.items()]


class StampJoin:
    """
    Joins x1, s and u that arrive on separate topics into control steps, in stamp order.

    Each topic delivers its samples in stamp order, so a stamp is complete once all three are
    in, and every older stamp that is still incomplete lost one of its samples (it is dropped
    and counted, as a step without all three does not count). Memory is bounded by the
    distance between the topics, not by the run; so is the work per sample, O(log) of it (the
    pending stamps in a heap: a scan of them all would make a reader that falls behind slower
    still).
    """

    PARTS = ('x1', 's', 'u')

    def __init__(self, summary: RunSummary):
        self.summary = summary
        self.dropped = 0
        self.lost: Counter = Counter()   # dropped steps by the parts they lacked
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
            self.lost[missing(self._pending.pop(heapq.heappop(self._stamps)))] += 1
            self.dropped += 1
        heapq.heappop(self._stamps)
        del self._pending[ns]
        self.newest = ns
        self.summary.add(ns * 1e-9, sample['x1'], sample['s'], sample['u'])

    def seen(self) -> int:
        """Return the number of stamps any part came for: joined, dropped or pending."""
        return self.summary.steps + self.dropped + len(self._pending)

    def unjoined(self, plant_states: Optional[int] = None) -> dict:
        """
        Return the steps not joined, by reason (`UNJOINED_WHY`), as a summary's `unjoined`.

        `plant_states`: how many states the plant published (stamps 0 ... n - 1; None when not
        known): those no part came for count as 'no answer'. Steps still pending count as
        'in flight'; the dropped ones by the parts they lacked ('no x1', 'no s, torque', ...).
        """
        reasons = dict(sorted(self.lost.items()))
        if self._pending:
            reasons['in flight'] = len(self._pending)
        if plant_states is not None and plant_states > self.seen():
            reasons = {'no answer': plant_states - self.seen(), **reasons}
        return unjoined_steps(plant_states, reasons)


def missing(sample: dict) -> str:
    """Return 'no x1', 'no s, torque', ... for a step that holds only the parts in `sample`."""
    return 'no ' + ', '.join(_PART_NAMES[p] for p in StampJoin.PARTS if p not in sample)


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
