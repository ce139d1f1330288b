"""
What a closed-loop run produced: the summary, and the verdict on how its nodes ended.

Built from the nodes' final report records (`ros/final_report.py`): the controller's gives the
run summary of the steps it answered (or, when it left none, the newest the run monitor
holds), the laws and the steps each answered first; the plant's how many states it published
and its real-time or pacing figures; the recorder's what it lost. The run's `RunReport` is
what `run --json` writes.
"""

from dataclasses import dataclass, field, fields, replace
from pathlib import Path
import signal
from typing import Dict, List, Optional

from pendulum3d_ros.core.node_param_table import Mode
from pendulum3d_ros.core.run_report import AnswerReport, Realtime, RunReport
from pendulum3d_ros.core.simulation import describe, dt_nanoseconds
from pendulum3d_ros.core.summary import law_list, summary_of, unjoined_steps
from pendulum3d_ros.ros.final_report import ControllerReport, PlantReport
from pendulum3d_ros.ros.node_set import NodeSet, STOP_TIMEOUT
from pendulum3d_ros.ros.processes import BACKGROUND

#: Exit codes of a node ended by the interruption itself (its signal before rclpy's handlers).
INTERRUPTED_CODES = (0, -signal.SIGINT, -signal.SIGTERM)


@dataclass
class RunOutcome:
    """What a closed-loop run over DDS produced."""

    report: RunReport
    samples: Dict[str, Dict[int, tuple]]
    active_controllers: List[str]
    exit_codes: Dict[str, int]
    log_dir: Path
    interrupted: bool = False
    messages: List[str] = field(default_factory=list)     # what went wrong: the run fails
    notes: List[str] = field(default_factory=list)        # worth saying, not a failure
    reports: Dict[str, object] = field(default_factory=dict)  # {node: final report record}

    @property
    def summary(self) -> dict:
        """Return the run's report as the JSON object `run --json` writes."""
        return self.report.json()


def answered_summary(reports: Dict[str, object], monitor) -> Optional[AnswerReport]:
    """
    Return the controller's `AnswerReport`: its final report's, else the monitor's.

    None when the controller answered no state.
    """
    controller = reports.get('controller')
    return (controller.summary if controller else None) or monitor.answered


def summarize(nodes: NodeSet, answered: AnswerReport, monitor, reports: Dict[str, object],
              wall: float) -> RunReport:
    """Return the run's report: the controller's `answered_summary` with the nodes' reports."""
    scenario = nodes.scenario
    plant: Optional[PlantReport] = reports.get('plant')
    states = plant_states(plant, scenario)
    unanswered = 0 if states is None else states - answered.figures.steps
    report = summary_of(answered.figures, describe(scenario), wall,
                        laws(reports.get('controller'), monitor.active),
                        unjoined_steps(states, {'no answer': unanswered}
                                       if unanswered > 0 else {}))
    if nodes.mode is Mode.REALTIME and plant:
        report = replace(report, realtime=Realtime(
            **{f.name: getattr(plant, f.name) for f in fields(Realtime)}))
    if nodes.rate and plant and plant.paced:
        report = replace(report, paced=plant.paced)
    return report


def judge_exits(exit_codes: Dict[str, int], killed: List[str], interrupted: bool,
                messages: List[str], logs: Path, reports: Dict[str, dict]) -> List[str]:
    """
    Add to `messages` the exits and the recorder's losses that fail the run; return the notes.

    A background node killed for not stopping in time is a note, and so is a node ended by
    the interruption itself. A recorder that ended without a report (killed) fails the run:
    nothing says its bag is complete.
    """
    notes = []
    for node, code in exit_codes.items():
        if node in killed and node in BACKGROUND:
            notes.append(f'{node} did not stop within {STOP_TIMEOUT:g} s (it runs on idle CPU '
                         'time only, and the machine is busy): killed')
        elif code != 0 and not (interrupted and code in INTERRUPTED_CODES) and not any(
                m.startswith(f'{node} exited') for m in messages):
            messages.append(f'{node} exited with {code}; see {logs / f"{node}.log"}')
    if 'recorder' in exit_codes:
        report = reports.get('recorder')
        lost = report.lost if report else None
        if report is None and exit_codes['recorder'] == 0:
            messages.append('the recorder wrote no final report: what it recorded is not '
                            f'known; see {logs / "recorder.log"}')
        elif lost:
            messages.append(f'the recorder lost {sum(lost.values())} messages ('
                            + ', '.join(f'{topic} {n}' for topic, n in sorted(lost.items()))
                            + f'): the bag is not complete; see {logs / "recorder.log"}')
    return notes


def laws(controller: Optional[ControllerReport], names: List[str]) -> List[dict]:
    """
    Return the summary's `laws`: the controller's (the step each law answered first), exact.

    Without its final report (it was killed) the names the monitor saw on active_controller,
    the first from 0 s and the others from an unknown time (None).
    """
    if controller and controller.laws:
        return law_list((ns, name) for ns, name in controller.laws)
    return law_list((0 if i == 0 else None, name) for i, name in enumerate(names))


def plant_states(plant: Optional[PlantReport], scenario) -> Optional[int]:
    """Return how many states the plant published (stamps 0 ... n - 1), None if unknown."""
    if not plant or plant.last_state_ns < 0:
        return None
    return plant.last_state_ns // dt_nanoseconds(scenario.dt) + 1
