"""
The node set of a closed-loop run: one description for `pendulum3d run` and the launch file.

`NodeSet` says which executables run (controller and reference, or `composed`; the viz; the
recorder when recording; the plant) and what each node is told beyond the scenario's params
file: `NodeSet.overrides` gives params-file sections, one per node, written to a second file
that comes after the scenario file on every node's command line
(``--params-file SCENARIO --params-file overrides.yaml``). rcl gives a node the values of its
own section over those of ``/**``, whatever the order of the files, and within one section the
later file's value: so only a node's own section in the later file beats the scenario file's
``plant:`` or ``controller:`` values. A ``-p name:=value``, and a dict that launch_ros writes
for a Node without a namespace (under ``/**``), are wildcard values and lose to them.

No rclpy here: the launch file builds the set from its arguments (`from_launch_arguments`)
before any node exists.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Tuple

from pendulum3d_ros.core import config
from pendulum3d_ros.core.controllers import flat_values
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.param import plain
import yaml

PACKAGE = 'pendulum3d_ros'
OVERRIDES = 'overrides.yaml'      # the run's node-specific values, beside the node logs
MODES = ('lockstep', 'realtime')
STOP_TIMEOUT = 15.0               # [s] for a node to end once told to, before it is killed

#: The launch file's arguments: (name, default, description). Empty: the scenario file's value
#: (controller, integrator, dt, duration), no recording (record).
LAUNCH_ARGUMENTS = (
    ('scenario', 'upright', 'upright | tracking, or a params file of the same layout'),
    ('controller', '', "gptsmc | gsmc | gfntsmc; empty: the scenario file's"),
    ('mode', 'lockstep', 'lockstep | realtime'),
    ('record', '', 'a new bag folder to record every topic to; empty: no recording'),
    ('viz', 'true', 'start the viz node, markers and transform for a 3D view (true | false)'),
    ('composed', 'false', 'controller, reference and plant in one process (true | false)'),
    ('duration', '', "sim time [s], 0: until Ctrl-C; empty: the scenario file's"),
    ('integrator', '', "euler | rk4; empty: the scenario file's"),
    ('dt', '', "step [s]; empty: the scenario file's"),
    ('compression', 'none', 'chunk compression of the recording: none | zstd'),
    ('max_bag_size', '0', 'split the recording into files of this many bytes (0: one file)'),
    ('max_bag_duration', '0', 'split the recording every this many s of log time (0: never)'),
    ('settle_tol', '0.001', '|x1| below which the run counts as settled (bag metrics)'),
    ('realtime_priority', '0', 'SCHED_FIFO priority of plant and controller (0: normal)'),
)


def controller_values(scenario: config.Scenario, parameters: Mapping) -> dict:
    """
    Return the controller's overrides: the law and `parameters` as the scenario checked them.

    Each value is of its parameter's type (`--set gptsmc.kappa=1` gives 1.0, which the node's
    double parameter takes, and `gptsmc.delta=1e-6` the number, not the text YAML 1.1 reads).
    """
    checked = flat_values(scenario.controller)
    return {'controller': scenario.controller.kind.value,
            **{name: checked.get(name, value) for name, value in parameters.items()
               if not name.startswith('perturbation.')}}


def perturbation_values(scenario: config.Scenario, parameters: Mapping) -> dict:
    """Return the plant's ``perturbation.*`` overrides among `parameters`, as checked."""
    return {name: plain(getattr(scenario.perturbation, name.partition('.')[2]))
            for name in parameters if name.startswith('perturbation.')}


#: [s] of sim time a lockstep loop may run ahead of what the live view has been sent.
LIVE_WINDOW_S = 0.1


@dataclass(frozen=True)
class NodeSet:
    """One run's nodes and what each is told beyond the scenario file (see the module)."""

    scenario: config.Scenario            # with the run's controller, integrator, dt, duration
    params_file: Path                    # the scenario's params file, every node reads it
    mode: str = 'lockstep'
    record: Optional[str] = None         # the bag folder; None: no recorder
    viz: bool = False
    composed: bool = False               # controller, reference and plant in one process
    settle_tol: float = 1e-3             # the controller's run summary, the bag's readers
    compression: str = 'none'
    max_bag_size: int = 0                # [bytes] 0: one file
    max_bag_duration: float = 0.0        # [s] of log time, 0: one file
    realtime_priority: int = 0           # SCHED_FIFO of plant and controller, 0: normal
    rate: float = 0.0                    # lockstep paced to at most rate x wall time; 0: free
    live_view: bool = False              # a Foxglove bridge listens (ros/foxglove.py)
    # `pendulum3d run`'s run monitor, which the plant waits for: it reads no per-step topic (the
    # controller keeps the summary); keeping every sample it reads every plant topic and is
    # waited for as a recorder.
    monitor: bool = False
    monitor_samples: bool = False
    parameters: Mapping = field(default_factory=dict)        # controller's, as given
    plant_parameters: Mapping = field(default_factory=dict)  # e.g. {'torque_timeout': 30.0}

    def __post_init__(self):
        if self.mode not in MODES:
            raise ParameterError(f'mode {self.mode!r} is none of {" | ".join(MODES)}')
        if not (self.rate >= 0.0 and self.rate < float('inf')):
            raise ParameterError(f'rate must be a finite number >= 0 (0: as fast as '
                                 f'possible), not {self.rate}')
        if self.rate and self.mode != 'lockstep':
            raise ParameterError(f'rate = {self.rate:g} paces lockstep; {self.mode} runs at the '
                                 'wall clock by itself (leave the rate out, or run lockstep)')
        if self.record is not None:
            # The nodes may run in another folder than the one that describes them.
            object.__setattr__(self, 'record', os.path.abspath(self.record))

    @classmethod
    def load(cls, scenario: str = 'upright', *, controller: Optional[str] = None,
             integrator: Optional[str] = None, dt: Optional[float] = None,
             duration: Optional[float] = None, parameters: Optional[Mapping] = None,
             **options) -> 'NodeSet':
        """Return the set running `scenario` (a name or params file) with these overrides."""
        loaded = config.load_scenario(scenario, controller=controller, integrator=integrator,
                                      dt=dt, duration=duration, parameters=parameters)
        return cls(loaded, config.scenario_path(scenario), parameters=dict(parameters or {}),
                   **options)

    @property
    def driver(self) -> str:
        """Return the executable whose end (exit code 0) is the end of the run."""
        return 'composed' if self.composed else 'plant'

    def executables(self) -> Tuple[str, ...]:
        """Return the executables in the order they start: the plant, which waits, last."""
        first = ('composed',) if self.composed else ('controller', 'reference')
        return (first + (('viz',) if self.viz else ())
                + (('recorder',) if self.record is not None else ())
                + (() if self.composed else ('plant',)))

    def custom_data(self) -> Dict[str, str]:
        """Return the run's description for the bag (what `bag metrics` and `bag plot` read)."""
        s = self.scenario
        return {'scenario': s.name, 'controller': s.controller.kind.value,
                'integrator': s.integrator.value, 'dt': repr(s.dt),
                'duration': repr(s.duration), 'mode': self.mode, 'rate': repr(float(self.rate)),
                'T_c': repr(s.controller.gptsmc.T_c), 'settle_tol': repr(self.settle_tol)}

    def overrides(self) -> Dict[str, dict]:
        """Return {section: values}: each node's own values, and the run's dt for all."""
        s = self.scenario
        recorders = int(self.record is not None) + int(self.monitor and self.monitor_samples)
        plant = {'duration': s.duration, 'integrator': s.integrator.value,
                 'mode': self.mode, 'rate': float(self.rate), 'wait_for_recorders': recorders,
                 'wait_for_monitors': int(self.monitor and not self.monitor_samples),
                 'wait_for_viewers': int(self.viz),
                 'realtime_priority': self.realtime_priority}
        if self.live_view and self.mode == 'lockstep':
            # The live view is a listener too (ros/foxglove.py): the loop stays this close to it.
            plant['listener_window'] = max(1, int(round(LIVE_WINDOW_S / s.dt)))
        sections = {
            'plant': {**plant, **perturbation_values(s, self.parameters),
                      **self.plant_parameters},
            '/**': {'dt': s.dt},
            # Real time: answer the newest state (see qos.newest).
            'controller': {**controller_values(s, self.parameters),
                           'realtime_priority': self.realtime_priority,
                           'settle_tol': float(self.settle_tol),
                           **({'state_queue_depth': 1} if self.mode == 'realtime' else {})},
        }
        # The reference sends its commands ahead of the plant's /clock (nodes/reference.py).
        sections['reference'] = {'clock_period': sections['plant'].get(
            'clock_period', s.values['plant']['clock_period'])}
        if self.viz:     # the first frame at the first state; the view keeps up (nodes/viz.py)
            every_frame = self.record is not None and self.mode == 'lockstep'
            sections['viz'] = {
                'initial.euler123_deg': list(s.values['plant']['initial.euler123_deg']),
                'background': not (every_frame or self.live_view and self.rate),
                'every_frame': every_frame}
        if self.record is not None:
            sections['recorder'] = {
                'output': self.record, 'compression': self.compression,
                'custom_data': [f'{k}={v}' for k, v in self.custom_data().items()],
                'max_bag_size': int(self.max_bag_size),
                'max_bag_duration': float(self.max_bag_duration)}
        return sections

    def overrides_text(self) -> str:
        """Return `overrides` as a ROS params file."""
        return yaml.safe_dump({section: {'ros__parameters': values}
                               for section, values in self.overrides().items()})

    def write_overrides(self, folder: os.PathLike) -> Path:
        """Write the overrides file (`OVERRIDES`) into `folder`; return its path."""
        path = Path(folder) / OVERRIDES
        path.write_text(self.overrides_text())
        return path

    def params_files(self, overrides: os.PathLike) -> List[str]:
        """Return every node's params files, in order: the scenario's, then `overrides`."""
        return [str(self.params_file), str(overrides)]

    def ending(self, node: str, returncode: int) -> str:
        """Return why the set ends when `node` has exited with `returncode`."""
        if node == self.driver and returncode == 0:
            return f'{node} has finished the run'
        return f'{node} exited with {returncode}: the set ends with it'


def _number(kind, name: str, text: str):
    try:
        return kind(text)
    except ValueError:
        raise ParameterError(f'launch argument {name}:={text!r} is not '
                             f'{"an integer" if kind is int else "a number"}') from None


def _flag(name: str, text: str) -> bool:
    # The words launch's IfCondition takes.
    word = text.strip().lower()
    if word not in ('true', 'false', '1', '0'):
        raise ParameterError(f'launch argument {name}:={text!r} is none of true | false')
    return word in ('true', '1')


def from_launch_arguments(arguments: Mapping[str, str]) -> NodeSet:
    """Return the set the launch file's arguments (texts; see LAUNCH_ARGUMENTS) describe."""
    given = {name: default for name, default, _ in LAUNCH_ARGUMENTS}
    given.update(arguments)

    def optional(name, kind=str):
        text = given[name].strip()
        return _number(kind, name, text) if text and kind is not str else (text or None)

    return NodeSet.load(
        given['scenario'], controller=optional('controller'),
        integrator=optional('integrator'), dt=optional('dt', float),
        duration=optional('duration', float), mode=given['mode'].strip(),
        record=optional('record'), viz=_flag('viz', given['viz']),
        composed=_flag('composed', given['composed']), compression=given['compression'],
        settle_tol=_number(float, 'settle_tol', given['settle_tol']),
        max_bag_size=_number(int, 'max_bag_size', given['max_bag_size']),
        max_bag_duration=_number(float, 'max_bag_duration', given['max_bag_duration']),
        realtime_priority=_number(int, 'realtime_priority', given['realtime_priority']))
