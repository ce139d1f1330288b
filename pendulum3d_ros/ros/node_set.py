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

from dataclasses import dataclass
import os
from pathlib import Path
from typing import Dict, List, Mapping, Tuple

from pendulum3d_ros.core import config
from pendulum3d_ros.core.node_param_table import Mode
from pendulum3d_ros.plumbing import run_spec
from pendulum3d_ros.plumbing.run_spec import RunSpec
import yaml

PACKAGE = 'pendulum3d_ros'
OVERRIDES = 'overrides.yaml'      # the run's node-specific values, beside the node logs
STOP_TIMEOUT = 15.0               # [s] for a node to end once told to, before it is killed

#: RunSpec fields that are this process's, not the launch file's: the domain and log folder
#: are the environment's and launch's own, the live server runs in `pendulum3d run`.
NOT_LAUNCHED = ('domain', 'logs', 'foxglove_port', 'wait_for_viewer')


def launch_arguments() -> Tuple[Tuple[str, str, str], ...]:
    """Return the launch file's arguments (name, default text, description), from RunSpec."""
    return tuple((p.name, run_spec.to_text(p.default), p.description)
                 for p in run_spec.spec_params() if p.name not in NOT_LAUNCHED)


#: The launch file's arguments: (name, default, description). Empty: the field's default as
#: its description says (the scenario file's controller, integrator, dt, duration; the mode's
#: composition; no recording); ``parameters`` holds `--set`'s NAME=VALUE, space-separated.
LAUNCH_ARGUMENTS = launch_arguments()

#: [s] of sim time a lockstep loop may run ahead of what the live view has been sent.
LIVE_WINDOW_S = 0.1


@dataclass(frozen=True)
class NodeSet:
    """One run's nodes and what each is told beyond the scenario file (see the module)."""

    spec: RunSpec
    scenario: config.Scenario            # with the run's controller, integrator, dt, duration
    params_file: Path                    # the scenario's params file, every node reads it
    # `pendulum3d run`'s run monitor, which the plant waits for: it reads no per-step topic (the
    # controller keeps the summary); keeping every sample it reads every plant topic and is
    # waited for as a recorder.
    monitor: bool = False
    monitor_samples: bool = False

    @classmethod
    def of(cls, spec: RunSpec, **options) -> 'NodeSet':
        """Return the set that runs `spec` (`options`: monitor, monitor_samples)."""
        loaded = config.load_scenario(spec.scenario, controller=spec.controller,
                                      integrator=spec.integrator, dt=spec.dt,
                                      duration=spec.duration, parameters=spec.assignments())
        return cls(spec, loaded, config.scenario_path(spec.scenario), **options)

    @classmethod
    def load(cls, scenario: str = 'upright', *, monitor: bool = False,
             monitor_samples: bool = False, **fields) -> 'NodeSet':
        """Return the set of ``RunSpec(scenario, **fields)``."""
        return cls.of(RunSpec(scenario, **fields), monitor=monitor,
                      monitor_samples=monitor_samples)

    @property
    def mode(self) -> Mode:
        return self.spec.mode

    @property
    def record(self):
        return self.spec.record

    @property
    def viz(self) -> bool:
        return self.spec.viz

    @property
    def composed(self) -> bool:
        return self.spec.composed

    @property
    def rate(self) -> float:
        return self.spec.rate

    @property
    def live_view(self) -> bool:
        return self.spec.foxglove_port is not None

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

    def resolved(self) -> RunSpec:
        """Return the spec with the scenario's controller, integrator, dt and duration."""
        return run_spec.with_scenario(self.spec, self.scenario)

    def custom_data(self) -> Dict[str, str]:
        """Return the run's description for the bag (what `bag metrics` and `bag plot` read)."""
        recorded = run_spec.Recorded(self.resolved(), self.scenario.controller.gptsmc.T_c)
        return recorded.custom_data()

    def overrides(self) -> Dict[str, dict]:
        """Return {section: values}: each node's own values, and the run's dt for all."""
        s, spec = self.scenario, self.spec
        routed = config.route_assignments(spec.assignments())
        recorders = int(self.record is not None) + int(self.monitor and self.monitor_samples)
        plant = {**routed.get('plant', {}),
                 'duration': s.duration, 'integrator': s.integrator.value,
                 'mode': self.mode.value, 'rate': float(self.rate),
                 'wait_for_recorders': recorders,
                 'wait_for_monitors': int(self.monitor and not self.monitor_samples),
                 'wait_for_viewers': int(self.viz),
                 'realtime_priority': spec.realtime_priority}
        if self.live_view and self.mode is Mode.LOCKSTEP:
            # The live view is a listener too (ros/foxglove.py): the loop stays this close to it.
            plant['listener_window'] = max(1, int(round(LIVE_WINDOW_S / s.dt)))
        sections = {
            'plant': plant,
            '/**': {'dt': s.dt},
            # Real time: answer the newest state (see qos.newest).
            'controller': {**routed.get('controller', {}),
                           'controller': s.controller.kind.value,
                           'realtime_priority': spec.realtime_priority,
                           'settle_tol': float(spec.settle_tol),
                           **({'state_queue_depth': 1} if self.mode is Mode.REALTIME else {})},
        }
        # The reference sends its commands ahead of the plant's /clock (nodes/reference.py).
        sections['reference'] = {**routed.get('reference', {}), 'clock_period': plant.get(
            'clock_period', s.values['plant']['clock_period'])}
        if self.viz:     # the first frame at the first state; the view keeps up (nodes/viz.py)
            every_frame = self.record is not None and self.mode is Mode.LOCKSTEP
            sections['viz'] = {
                **routed.get('viz', {}),
                'initial.euler123_deg': list(s.values['plant']['initial.euler123_deg']),
                'background': not (every_frame or self.live_view and self.rate),
                'every_frame': every_frame}
        if self.record is not None:
            sections['recorder'] = {
                'output': self.record, 'compression': spec.compression,
                'custom_data': [f'{k}={v}' for k, v in self.custom_data().items()],
                'max_bag_size': int(spec.max_bag_size),
                'max_bag_duration': float(spec.max_bag_duration)}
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


def from_launch_arguments(arguments: Mapping[str, str]) -> NodeSet:
    """Return the set the launch file's arguments (texts; see LAUNCH_ARGUMENTS) describe."""
    return NodeSet.of(run_spec.from_texts(arguments, 'launch argument'))
