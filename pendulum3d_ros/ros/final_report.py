"""
The nodes' final reports as files: what `pendulum3d run` reads once the set has ended.

A node that ends writes its report record (`SCHEMAS`: counts, losses, laws, ...) as
``NODE.json`` into the folder named by the environment variable `REPORTS_ENV`, which the
supervisor sets for the processes it starts; without it nothing is written (a node under
``ros2 launch``). The file
is written next to its final name and renamed over it, so a reader sees the whole report or
none, never a part (a node killed mid-write leaves no report). Nothing here depends on the log
format (``RCUTILS_CONSOLE_OUTPUT_FORMAT``): the log line `final report: {JSON}` is for people.
`read` gives the records back, every field's type checked, refusing NaN and infinity.
"""

from __future__ import annotations

from dataclasses import dataclass
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Dict, Mapping, Optional

from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.jsonfile import DocumentError
from pendulum3d_ros.core.run_report import AnswerReport, Paced

REPORTS_ENV = 'PENDULUM3D_REPORTS'
SUFFIX = '.json'


class ReportError(DocumentError):
    """A final report that is not the node's schema (or not strict JSON)."""


@dataclass(frozen=True)
class Process:
    """What a node's process cost: its id and CPU time [s] (every thread)."""

    pid: int
    cpu_s: float

    @classmethod
    def now(cls) -> 'Process':
        """Return this process's id and CPU time so far: what its node cost."""
        return cls(os.getpid(), time.process_time())


@dataclass(frozen=True)
class PlantReport:
    """The plant's final report: the loop's counts (plumbing/plant_loop.py `figures`)."""

    t: float                         # [s] sim time reached
    steps: int
    timeouts: int
    stale: int
    bad: int
    on_time: int
    late: int
    missing: int
    held: int
    held_s: float
    rejected: dict                   # {reason: count}
    state_finite: bool
    max_torque: float                # [N m]
    last_state_ns: int               # -1: no state published
    scheduling: str
    process: Process
    paced: Optional[Paced] = None    # paced lockstep
    # Real time; a percentile past the histogram's last bin is None (null).
    latency_p50_ms: Optional[float] = None
    latency_p99_ms: Optional[float] = None
    steps_per_s_wall: Optional[float] = None


@dataclass(frozen=True)
class ControllerReport:
    """The controller's final report: refusals, losses, the laws and the run summary."""

    rejected: dict
    lost_commands: int
    dropped_states: int
    dropped_commands: int
    waiting_states: int
    max_torque: float
    laws: list                       # [[ns the law answered first, name], ...]
    summary: Optional[AnswerReport]  # None: no state answered
    process: Process


@dataclass(frozen=True)
class ReferenceReport:
    """The reference's final report: the command batches sent."""

    batches: int
    process: Process


@dataclass(frozen=True)
class RecorderReport:
    """The recorder's final report: what it wrote, lost and could not read, its stalls."""

    messages: int
    finished: bool                   # metadata.yaml written
    unparsable_stamps: int           # messages too short for their stamp
    resubscribed: int                # topics subscribed again with a weaker QoS
    stalls: int                      # turns later than `STALL`
    stalled_s: float
    lost: dict                       # {topic: messages DDS will never deliver}
    process: Process


@dataclass(frozen=True)
class VizReport:
    """The viz's final report: frames drawn, and those due but not drawn (live)."""

    frames_drawn: int
    frames_dropped: int
    every_frame: bool
    process: Process


#: Each node's report record; a node not named here writes any JSON object.
SCHEMAS = {'plant': PlantReport, 'controller': ControllerReport, 'reference': ReferenceReport,
           'recorder': RecorderReport, 'viz': VizReport}


def check(node: str, figures: dict):
    """Return `node`'s report record of `figures`; ReportError if not of its schema."""
    cls = SCHEMAS.get(node)
    if cls is None:
        return figures
    try:
        return jsonfile.record_of(cls, figures, f'{node} report')
    except DocumentError as error:
        raise ReportError(str(error)) from None


def folder(env: Optional[Mapping] = None) -> Optional[Path]:
    """Return the reports folder `env` (default os.environ) names, None if none."""
    value = (os.environ if env is None else env).get(REPORTS_ENV)
    return Path(value) if value else None


def write(node: str, figures, env: Optional[Mapping] = None) -> Optional[Path]:
    """Write `figures` (a record) as `node`'s report, atomically; its path, None: no folder."""
    where = folder(env)
    if where is None:
        return None
    path = where / f'{node}{SUFFIX}'
    handle, temporary = tempfile.mkstemp(prefix=f'.{node}-', suffix='.tmp', dir=where)
    try:
        with os.fdopen(handle, 'w') as out:
            out.write(jsonfile.compact(figures))
        os.replace(temporary, path)
    except BaseException:
        os.unlink(temporary)
        raise
    return path


def read(where: os.PathLike) -> Dict[str, object]:
    """Return {node: report record} of the reports in folder `where` (none if it is not)."""
    found = {}
    for path in sorted(Path(where).glob(f'*{SUFFIX}')):
        node = path.name[:-len(SUFFIX)]
        try:
            document = jsonfile.loads(path.read_text())
        except ValueError as error:
            raise ReportError(f'{path}: {error}') from None
        found[node] = check(node, document)
    return found


def clear(where: os.PathLike) -> Path:
    """Make `where` an empty reports folder (a previous run's reports removed); return it."""
    where = Path(where)
    where.mkdir(parents=True, exist_ok=True)
    for path in where.glob(f'*{SUFFIX}'):
        path.unlink()
    return where


class FinalReportFile:
    """Mixin for a node with `final_report()` (its record) and `NODE_NAME`: `close()` writes it."""

    def close(self) -> None:
        """Write the final report's file once, then close as the next class does (the log)."""
        if not getattr(self, '_report_written', False):
            self._report_written = True
            try:
                write(self.NODE_NAME, self.final_report())
            except OSError as error:
                print(f'[{self.NODE_NAME}] error: the final report was not written: {error}',
                      file=sys.stderr)
        super().close()
