"""
What a run reports on the way back, as records: its summary, the parts the nodes send.

`RunReport` is one run's summary, what `simulate --json`, `run --json` and `bag metrics
--json` write (`RunReport.json`, strict JSON: a number that is not finite is null): the run's
description, the laws, the steps and those not joined, the wall time, the `Metrics`, and for
a run over DDS the plant's `Realtime` or `Paced` figures. `Figures` are what a `RunSummary`
has counted, `AnswerReport` what the controller sends of them as it answers (its latched
`_run_summary` and its final report). `jsonfile.record_of` reads each back, every field's
type checked; the nodes' own report records (`ros/final_report.py`) are made of these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from pendulum3d_ros.core.jsonfile import document_of, FLAT, OMITTED


@dataclass(frozen=True)
class Metrics:
    """A run's metrics (`summary.RunSummary`), None where undefined (never settled, ...)."""

    settling_time_s: Optional[float]
    attitude_error_at_tc: Optional[float]
    final_attitude_error: Optional[float]
    max_sliding_norm: Optional[float]
    peak_torque_norm: Optional[float]
    overshoot_pct: Optional[float]
    torque_tv_after_settle: Optional[float]


@dataclass(frozen=True)
class Figures:
    """What a `RunSummary` has counted: its steps and their metrics."""

    steps: int
    metrics: Metrics = field(metadata=FLAT)


@dataclass(frozen=True)
class AnswerReport:
    """The controller's summary of the steps it answered (`summary.AnswerSummary.report`)."""

    newest_ns: int                   # the newest stamp answered
    wall_time_s: float               # [s] from the first answer to the newest
    figures: Figures = field(metadata=FLAT)


@dataclass(frozen=True)
class Description:
    """What ran: the scenario, the law it started with, the integrator, dt, duration."""

    scenario: Optional[str]
    controller: Optional[str]
    integrator: Optional[str]
    dt: Optional[float]              # [s]
    duration: Optional[float]        # [s] of sim time


@dataclass(frozen=True)
class Realtime:
    """The plant's real-time figures; a percentile past the histogram's last bin is None."""

    steps: int
    on_time: int
    late: int
    missing: int
    latency_p50_ms: Optional[float]
    latency_p99_ms: Optional[float]
    steps_per_s_wall: Optional[float]
    scheduling: str                  # the plant process's, e.g. 'SCHED_FIFO 10'


@dataclass(frozen=True)
class Paced:
    """The plant's pacing figures (`pacing.Pacer.report`)."""

    rate: float                      # sim time at most rate x wall time
    fell_behind: int                 # restarts of the schedule
    lost_s: float                    # [s] of wall time behind the schedule


@dataclass(frozen=True)
class RunReport:
    """One run's summary (see the module): what `--json` writes."""

    description: Description = field(metadata=FLAT)
    laws: list                       # [{'controller': name, 'from_s': t or None}, ...]
    steps: int
    unjoined: dict                   # `summary.unjoined_steps`
    wall_time_s: float
    metrics: Metrics = field(metadata=FLAT)
    realtime: Optional[Realtime] = field(default=None, metadata=OMITTED)
    paced: Optional[Paced] = field(default=None, metadata=OMITTED)

    def json(self) -> dict:
        """Return the report as its JSON object (`jsonfile` writes non-finite numbers null)."""
        return document_of(self)
