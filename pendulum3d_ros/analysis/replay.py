"""
Re-driving a controller from a recording, open loop: the torque it would have applied.

The recorded states (``state``) and attitude commands (``command``) are fed, in log-time
order, through a controller: offline through `ControlStep`, the control step the controller
node runs (`replay_offline`), or through a real controller node over DDS
(`pendulum3d_ros.ros.dds_replay`). Each answer is set against the torque recorded for the same
stamp (`compare`). With the law that was recorded the two are equal (a regression check of
the law and of the bag); with another law the difference is what the other law would have
commanded from the same states. Open loop: the plant does not respond to the replayed
torque, so past the first step where they differ, the states are those the recorded law
produced, not those the other law would have led to.

As the node does: a state whose bytes equal the one last answered is a re-send (the lockstep
plant repeats its first state until a torque comes) and gets no new answer; a state or a
command that the node would refuse (not finite, not a rotation, another frame) is counted and
skipped. Messages are decoded from the schemas the bag stores (mcap_ros2), and read into the
core's tuples by `plumbing.messages`, as the node reads its own.

The law and its gains: the scenario's params file (custom_data ``scenario``, or the one
given), the law asked for (default the recorded one: custom_data ``controller``, else the
first ``active_controller``), and ``--set`` values, which must repeat the run's own ``--set``
values for a regression check (custom_data does not hold them).
"""

from dataclasses import dataclass
from dataclasses import field
import math
from pathlib import Path
from typing import Dict, List, Optional, Tuple

from pendulum3d_ros import bag
from pendulum3d_ros.analysis.figures import finish_figure, new_figure
from pendulum3d_ros.analysis.recording import find_topics, recorded as recorded_run
from pendulum3d_ros.analysis.recording import stamped_vector
from pendulum3d_ros.core import config
from pendulum3d_ros.core.control_step import ControlStep
from pendulum3d_ros.core.controllers import ControllerConfig
from pendulum3d_ros.core.exceptions import BagError
from pendulum3d_ros.core.plant import PlantParams
from pendulum3d_ros.core.vec3 import norm, sub, Vec
from pendulum3d_ros.plumbing.messages import command_from_msg, reason, state_from_msg
from pendulum3d_ros.plumbing.topic_table import topic as table_topic

_INPUTS = ('state', 'command')
_TYPES = {name: table_topic(name).type_name for name in _INPUTS + ('torque',)}


@dataclass
class ReplaySetup:
    """What a replay needs: the bag, its topics, the scenario and the law to run."""

    bag: Path
    topics: Dict[str, str]           # short name -> the bag's full topic name
    scenario_name: str               # as `pendulum3d run --scenario` takes it
    scenario: config.Scenario
    law: ControllerConfig
    model: PlantParams
    recorded_law: Optional[str]
    parameters: dict = field(default_factory=dict)


def _custom_data(bag_dir: Path) -> dict:
    try:
        custom = bag.read_metadata(bag.bag_folder(bag_dir)).get('custom_data') or {}
    except BagError:
        return {}
    if not isinstance(custom, dict):
        return {}
    return {str(k): '' if v is None else str(v) for k, v in custom.items()}


def _first_active_controller(bag_dir: Path, topic: Optional[str]) -> Optional[str]:
    if topic is None:
        return None
    for message in bag.read_messages(bag_dir, [topic]):
        return str(bag.decode_message(message).data)
    return None


def replay_setup(bag_dir, controller: Optional[str] = None, parameters: Optional[dict] = None,
                 scenario: Optional[str] = None) -> ReplaySetup:
    """
    Return what replaying bag `bag_dir` with `controller` (default the recorded law) needs.

    :raises BagError: naming what is missing: the state, command or torque topic, the
        scenario (no custom_data and none given), the law (none recorded and none given).
    """
    bag_dir = Path(bag_dir)
    topics = find_topics(bag_dir, _INPUTS + ('torque', 'active_controller'))
    missing = [name for name in _INPUTS + ('torque',) if name not in topics]
    if missing:
        raise BagError(f'bag {bag_dir} holds no {", ".join(missing)} topic: replaying a '
                       'controller needs the recorded states, commands and torques')
    types = {t.name: t.type_name for t in bag.summarize(bag_dir).topics}
    for name in _INPUTS:
        if types[topics[name]] != _TYPES[name]:
            raise BagError(f'topic {topics[name]} of bag {bag_dir} is {types[topics[name]]}, '
                           f'not {_TYPES[name]}')
    described = recorded_run(_custom_data(bag_dir), bag_dir)      # what the recorder was told
    run = described.spec
    scenario = scenario or (run.scenario if 'scenario' in described.given else None)
    if not scenario:
        raise BagError(f'bag {bag_dir} names no scenario (no custom_data scenario): give '
                       '--scenario upright|tracking|PARAMS_FILE')
    recorded = run.controller or _first_active_controller(
        bag_dir, topics.get('active_controller'))
    kind = controller or recorded
    if not kind:
        raise BagError(f'bag {bag_dir} names no controller (no custom_data controller, no '
                       'active_controller): give --controller')
    # The run's own --set values first (its custom_data), then the replay's.
    parameters = {**run.assignments(), **(parameters or {})}
    loaded = config.load_scenario(scenario, controller=kind, parameters=parameters, dt=run.dt)
    return ReplaySetup(bag_dir, topics, scenario, loaded, loaded.controller,
                       config.plant_from_values(loaded.values['controller']), recorded,
                       parameters)


@dataclass
class Answers:
    """The torques a replayed controller gave, by stamp, and what it refused or skipped."""

    torques: Dict[int, Vec] = field(default_factory=dict)
    refused: Dict[str, int] = field(default_factory=dict)
    resent_states: int = 0
    lost_commands: int = 0
    unanswered: int = 0              # states no torque came for (over DDS: within the wait)

    def refuse(self, error: ValueError) -> None:
        """Count a message the node would refuse, by its reason."""
        key = reason(error)
        self.refused[key] = self.refused.get(key, 0) + 1


def recorded_inputs(setup: ReplaySetup):
    """Yield (short name, message) of the recorded states and commands, in log-time order."""
    names = {setup.topics[name]: name for name in _INPUTS}
    for message in bag.read_messages(setup.bag, list(names)):
        yield names[message.topic], message


def replay_offline(setup: ReplaySetup) -> Answers:
    """Feed the recorded states and commands through `ControlStep`; return its torques."""
    step = ControlStep(setup.law, setup.model)
    answers = Answers()
    last_state = last_answered = None
    for name, message in recorded_inputs(setup):
        try:
            decoded = bag.decode_message(message)
            if name == 'state':
                if last_answered is not None and message.data == last_answered:
                    answers.resent_states += 1
                    continue
                ns, p, w = state_from_msg(decoded)
                last_state = message.data
                given = step.add_state(ns, p, w)
            else:
                given = [answer for ns, command in command_from_msg(decoded)
                         for answer in step.add_command(ns, command)]
        except ValueError as error:
            answers.refuse(error)
            continue
        for answer in given:
            answers.torques[answer.ns] = answer.output.u
        if given:
            last_answered = last_state
    answers.lost_commands = step.lost_commands
    answers.unanswered = len(step.states)
    if step.nonfinite:
        answers.refused['not finite output'] = step.nonfinite
    return answers


def recorded_torques(setup: ReplaySetup) -> Dict[int, Vec]:
    """Return stamp -> the torque the bag recorded (the first, for a re-sent one)."""
    out: Dict[int, Vec] = {}
    for message in bag.read_messages(setup.bag, [setup.topics['torque']]):
        schema = message.schema.text if message.schema is not None else None
        ns, u = stamped_vector(message.type_name, message.data, schema)
        out.setdefault(ns, tuple(u))
    return out


@dataclass
class Comparison:
    """The replayed torques against the recorded ones, step by step."""

    rows: List[Tuple[int, Vec, Vec]]        # (stamp ns, replayed u, recorded u), by stamp
    replayed_only: int                      # answers with no recorded torque of their stamp
    recorded_only: int                      # recorded torques the replay did not answer

    @property
    def differences(self) -> List[float]:
        """Return |u_replayed - u_recorded| of every row [N m]."""
        return [norm(sub(replayed, recorded)) for _, replayed, recorded in self.rows]

    def worst(self) -> Optional[Tuple[int, float]]:
        """Return (stamp ns, |delta u|) of the largest difference, None without a row."""
        differences = self.differences
        if not differences:
            return None
        index = max(range(len(differences)), key=differences.__getitem__)
        return self.rows[index][0], differences[index]

    def rms(self) -> Optional[float]:
        """Return the root mean square of |delta u| [N m], None without a row."""
        differences = self.differences
        if not differences:
            return None
        return math.sqrt(sum(d * d for d in differences) / len(differences))


def compare(replayed: Dict[int, Vec], recorded: Dict[int, Vec]) -> Comparison:
    """Set each replayed torque against the recorded one of its stamp."""
    both = sorted(set(replayed) & set(recorded))
    return Comparison([(ns, tuple(replayed[ns]), tuple(recorded[ns])) for ns in both],
                      len(set(replayed) - set(recorded)), len(set(recorded) - set(replayed)))


def write_csv(path, comparison: Comparison) -> Path:
    """Write the comparison, a row per step: t, replayed u, recorded u, |delta u|."""
    import csv
    path = Path(path)
    with open(path, 'w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(['t_s', 'u_replayed_x', 'u_replayed_y', 'u_replayed_z',
                         'u_recorded_x', 'u_recorded_y', 'u_recorded_z', 'delta_u_norm'])
        for (ns, replayed, recorded), difference in zip(comparison.rows,
                                                        comparison.differences):
            writer.writerow([repr(ns * 1e-9), *map(repr, replayed), *map(repr, recorded),
                             repr(difference)])
    return path


def plot(path, comparison: Comparison, replayed_label: str, recorded_label: str,
         title: str) -> Path:
    """Draw u replayed against u recorded per axis, and |delta u| (log scale), over t."""
    figure, axes = new_figure(4, 1, 9.0)
    t = [ns * 1e-9 for ns, _, _ in comparison.rows]
    for axis, name in enumerate('xyz'):
        ax = axes[axis][0]
        ax.plot(t, [row[2][axis] for row in comparison.rows], color='C7', linewidth=2.2,
                label=recorded_label)
        ax.plot(t, [row[1][axis] for row in comparison.rows], color='C0', linewidth=1.0,
                label=replayed_label)
        ax.set_ylabel(f'u_{name} [N m]')
    axes[0][0].legend(loc='upper right', fontsize='small')
    ax = axes[3][0]
    differences = comparison.differences
    positive = [(ti, d) for ti, d in zip(t, differences) if d > 0]
    if positive:
        ax.semilogy(*zip(*positive), color='C3', linewidth=1.0)
    else:
        ax.text(0.5, 0.5, 'equal at every step', transform=ax.transAxes, ha='center')
    ax.set_ylabel('|Δu| [N m]')
    return finish_figure(figure, axes, title, Path(path))
