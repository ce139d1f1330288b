"""
Every parameter of the set's nodes, from the core's dataclasses: one definition each.

The model, disturbance, reference and gains are the fields of `PlantParams`, `Disturbance`,
`ConstantReference`, `SinusoidReference` and the laws' gains (`param.described`); the plant's
departures from the paper's setting those of `Perturbation` (``perturbation.*``). What belongs
to no model (the step, the run, the initial state, each node's loop settings) is a field of
the dataclasses below, the recorder's too (`Recording`). `NODE_PARAMS` gives each node's
list: the nodes declare exactly these (ros/param_declaration.py translates them), and the
offline loader (core/config.py) fills a params file's gaps from the same defaults and refuses a
key or a type no node has.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
from typing import Dict, List, Tuple

from pendulum3d_ros.core.controllers import (ControllerConfig, GfntsmcGains, GptsmcGains,
                                             GsmcGains)
from pendulum3d_ros.core.param_field import described, fields_of, Param, STRING, STRINGS
from pendulum3d_ros.core.perturbation import Perturbation
from pendulum3d_ros.core.plant import Disturbance, PlantParams
from pendulum3d_ros.core.reference import ConstantReference, SinusoidReference
from pendulum3d_ros.core.summary import SETTLE_TOL
from pendulum3d_ros.core.vec3 import Vec, ZERO


class Mode(enum.Enum):
    """Timing mode of the plant: lockstep (sim time waits for each torque) or real time."""

    LOCKSTEP = 'lockstep'
    REALTIME = 'realtime'


@dataclass(frozen=True)
class Timing:
    """The step and the rates every node of the set shares."""

    dt: float = described(0.001, 'control step [s]', 1e-6, 1.0, True)
    # Only the loop (state, command, torque) and what the summary needs (x1, s) travel
    # every step; the rest is for plots and can be recomputed from those exactly.
    plot_period: int = described(10, 'publish the plot-only topics (attitude_mrp, disturbance, '
                                 'applied_torque, command_mrp, x2, error_norm) every this many '
                                 'steps', 1, 1000000, True)
    # The reference sends the commands of this many steps in one message, ahead: one
    # delivery per batch to controller and recorder instead of one per step.
    command_batch: int = described(10, 'commands per command message (trajectory points, a '
                                   'step apart)', 1, 100, True)


@dataclass(frozen=True)
class Run:
    """How the plant integrates, for how long, from where."""

    integrator: str = described('euler', 'euler | rk4', read_only=True)
    duration: float = described(20.0, 'sim time to run [s]; 0 runs until shut down', 0.0, 1e7,
                                True)
    euler123_deg: Vec = described(ZERO, 'initial Euler 1-2-3 angles [deg]', read_only=True,
                                  name='initial.euler123_deg')
    rate: Vec = described(ZERO, 'initial body rate [rad/s]', read_only=True,
                          name='initial.rate')


@dataclass(frozen=True)
class Scheduling:
    """The real-time priority of the nodes on the critical path (plant, controller)."""

    realtime_priority: int = described(0, 'SCHED_FIFO priority for every thread of the '
                                       'process, on one CPU (0: normal scheduling)', 0, 99,
                                       True)


@dataclass(frozen=True)
class Clock:
    """How often the plant publishes /clock, which the reference sends its commands by."""

    # /clock drives the nodes' sim-time clocks (logs, the recorder's log time) and the
    # reference: every step would cost one delivery to every node (the README's Speed section).
    clock_period: int = described(10, 'publish /clock every this many steps (the reference: '
                                  "the plant's value)", 1, 1000000, True)


@dataclass(frozen=True)
class PlantLoop:
    """The plant node's loop: timing mode, pacing, waits and limits (ros/nodes/plant.py)."""

    mode: Mode = described(Mode.LOCKSTEP, ' | '.join(m.value for m in Mode), read_only=True)
    rate: float = described(0.0, 'lockstep: real-time factor, sim time paced to at most rate x '
                            'wall time (deterministic, as without it); 0 runs as fast as '
                            'possible', 0.0, 1e6, True)
    # Long enough that a loaded machine's late torque is waited for, not replaced by zero.
    torque_timeout: float = described(5.0, 'lockstep: wall seconds to wait for a torque before '
                                      'applying zero', 1e-3, 3600.0, True)
    wait_for_recorders: int = described(0, 'start once this many recorders read every plant '
                                        'topic', 0, 100, True)
    wait_for_monitors: int = described(0, 'start once this many run monitors (besides '
                                       "recorders) read the controller's _run_summary", 0,
                                       100, True)
    wait_for_viewers: int = described(0, 'start once this many viz nodes read the attitude and '
                                      "torque, and the recorders the viz's topics", 0, 100, True)
    # The upper bound is the writers' history, which the ROS layer knows (plant node).
    listener_window: int = described(500, 'lockstep: steps the loop may run ahead of its '
                                     'slowest listener (recorder, monitor), within the history '
                                     'the writers keep; 0 never waits (a starved listener may '
                                     'then lose messages)', 0, 1000000, True)
    report_period: float = described(2.0, 'wall seconds between statistics reports', 0.1,
                                     3600.0, True)
    torque_max_age: float = described(0.05, 'real time: a newest torque older than this [s of '
                                      'sim time] is not applied', 1e-6, 3600.0, True)
    torque_limit: float = described(1e5, 'a torque larger than this in norm [N m] is refused '
                                    '(counted, not applied)', 1e-3, 1e12, True)


@dataclass(frozen=True)
class ControllerLoop:
    """The controller node's queue of states."""

    state_queue_depth: int = described(100, 'states kept for the law: 1 in real time (answer '
                                       'the newest), the loop depth in lockstep', 1, 1000, True)


@dataclass(frozen=True)
class Summary:
    """What the controller's run summary counts as settled (core/summary.py)."""

    settle_tol: float = described(SETTLE_TOL, '|x1| below which the run summary counts the run as '
                                  'settled', 1e-12, 1e6, True)


@dataclass(frozen=True)
class Shape:
    """Which reference shape the reference node streams."""

    shape: str = described('constant', 'constant | sinusoid')


@dataclass(frozen=True)
class Viz:
    """The viz node's rates and scheduling."""

    rate: float = described(50.0, 'markers and transform per second of sim time [Hz]', 0.01,
                            1e4, True)
    poll_rate: float = described(100.0, 'readers polled per wall second [Hz]', 0.1, 1e4, True)
    background: bool = described(True, 'run under SCHED_IDLE, on CPU time the loop leaves; '
                                 'false: normal scheduling (a live view of a paced lockstep '
                                 'loop on a busy machine)', read_only=True)
    every_frame: bool = described(False, 'lockstep recording: read every plot sample, draw '
                                  'every frame and report progress, so the loop waits for the '
                                  'view; false: the newest only, frames dropped and counted',
                                  read_only=True)


#: The chunk compressions of a bag (bag/writer.py writes them).
COMPRESSIONS = ('none', 'zstd')


@dataclass(frozen=True)
class Recording:
    """The recorder's parameters (ros/nodes/recorder.py): the bag, what goes in, how."""

    output: str = described(STRING, 'bag folder to create (required; an existing one is never '
                            'overwritten)', read_only=True)
    topics: Tuple[str, ...] = described(STRINGS, 'topics to record (relative names resolve in '
                                        'the node namespace); with topic_pattern also empty, '
                                        'every topic is recorded', read_only=True)
    topic_pattern: str = described('', 'regular expression (re.search on the full name) of '
                                   'further topics to record', read_only=True)
    exclude_topics: Tuple[str, ...] = described(('/rosout', '/parameter_events'), 'topics '
                                                'never recorded unless named in topics',
                                                read_only=True)
    compression: str = described('none', 'chunk compression: ' + ' or '.join(COMPRESSIONS),
                                 read_only=True)
    # The MCAP C++ writer's chunk size, which rosbag2 uses.
    chunk_size: int = described(768 * 1024, 'bytes of messages per MCAP chunk', 1, 2 ** 31,
                                True)
    flush_period: float = described(1.0, 's after which an unfilled chunk is written out (the '
                                    'most a crash loses)', 0.001, 3600.0, True)
    discovery_period: float = described(0.5, 's between two looks for new topics', 0.01, 60.0,
                                        True)
    queue_depth: int = described(0, 'history of each subscription: 0 keeps all (a reliable '
                                 'publisher then waits for the recorder rather than lose a '
                                 'message), N keeps the last N', 0, 100000, True)
    max_bag_size: int = described(0, 'bytes after which the bag file is split, as ros2 bag '
                                  'record --max-bag-size (NAME_0.mcap, NAME_1.mcap, ...); 0 '
                                  'never splits', 0, 2 ** 62, True)
    max_bag_duration: float = described(0.0, 's of log time after which the bag file is split, '
                                        'as ros2 bag record --max-bag-duration; 0 never splits',
                                        0.0, 1e9, True)
    custom_data: Tuple[str, ...] = described(STRINGS, 'key=value strings written into the bag '
                                             'metadata custom_data (the run description: '
                                             'scenario, controller, integrator, dt, duration, '
                                             'T_c, ...)', read_only=True)


def model_params() -> List[Param]:
    """Return the physical constants of section 4 (model.*), read-only on every node."""
    return fields_of(PlantParams, 'model.')


def law_params() -> List[Param]:
    """Return the active law and every law's gains (controller, gptsmc.*, gsmc.*, ...)."""
    return (fields_of(ControllerConfig) + fields_of(GptsmcGains, 'gptsmc.')
            + fields_of(GsmcGains, 'gsmc.') + fields_of(GfntsmcGains, 'gfntsmc.'))


def reference_params() -> List[Param]:
    """Return the shape and both shapes' values (constant.p, sinusoid.*)."""
    return (fields_of(Shape) + fields_of(ConstantReference, 'constant.')
            + fields_of(SinusoidReference, 'sinusoid.'))


#: Each node's parameters.
NODE_PARAMS: Dict[str, Tuple[Param, ...]] = {
    'plant': tuple(model_params() + fields_of(Disturbance, 'disturbance.') + fields_of(Timing)
                   + fields_of(Run) + fields_of(PlantLoop) + fields_of(Clock)
                   + fields_of(Scheduling)
                   + fields_of(Perturbation, 'perturbation.', read_only=True)),
    'controller': tuple(model_params() + fields_of(Timing) + law_params()
                        + fields_of(ControllerLoop) + fields_of(Summary)
                        + fields_of(Scheduling)),
    'reference': tuple(fields_of(Timing) + fields_of(Clock) + reference_params()),
    'viz': tuple(model_params() + [p for p in fields_of(Run) if p.name == 'initial.euler123_deg']
                 + fields_of(Viz)),
    'recorder': tuple(fields_of(Recording)),
}

#: Parameters rclpy declares on every node itself.
BUILT_IN = {'use_sim_time': Param('use_sim_time', False, 'follow /clock')}


def defaults(node: str) -> Dict[str, object]:
    """Return {name: default} of every parameter of `node`."""
    return {p.name: p.default for p in NODE_PARAMS[node]}


def by_name(node: str) -> Dict[str, Param]:
    """Return {name: Param} of `node`, with the parameters rclpy declares itself."""
    return {**BUILT_IN, **{p.name: p for p in NODE_PARAMS[node]}}
