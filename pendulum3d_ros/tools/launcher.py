"""
Bring the node set up as separate processes (as `ros2 launch` would) and watch the run.

`run_closed_loop` starts controller, reference and (optionally) recorder, waits until their
topics are discovered, then starts the plant, which waits for its own subscribers. An
in-process monitor node subscribes to what the summary needs, shows progress (sim time,
real-time factor) and, when the plant has finished its duration or on Ctrl-C, the others are
ended with SIGINT. The summary is computed from what travelled over DDS.
"""

from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

from pendulum3d_ros import config, rosenv
from pendulum3d_ros.exceptions import Pendulum3dError
from pendulum3d_ros.metrics import metrics_from_stamped
from pendulum3d_ros.nodes import convert, qos
from pendulum3d_ros.nodes.common import make_executor
from pendulum3d_ros.simulation import dt_nanoseconds, step_count
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import String
import yaml

STOP_TIMEOUT = 15.0          # [s] for a node to end after SIGINT before it is killed
READY_TIMEOUT = 60.0         # [s] for the set to discover each other
# What controller and reference publish: the recorder must have subscribed before the plant
# starts, or the first samples would be missing from the bag.
_CONTROLLER_TOPICS = ('torque', 'x1', 'x2', 's', 'error_norm', 'active_controller', 'command',
                      'command_mrp')


class LaunchError(Pendulum3dError, RuntimeError):
    """The node set could not be brought up or did not end cleanly."""


class Monitor(Node):
    """Collects state, torque, x1, s (keyed by stamp) and the active law, for the summary."""

    WATCHED = ('state', 'torque', 'x1', 's', 'attitude_mrp', 'disturbance')

    def __init__(self, context):
        super().__init__('monitor', context=context,
                         parameter_overrides=[Parameter('use_sim_time', value=False)])
        self.samples: Dict[str, Dict[int, tuple]] = {name: {} for name in self.WATCHED}
        self.active: List[str] = []
        self.latest_ns = -1
        self.torque_wall = [None, None]     # wall time of the first and the latest torque
        self.bad_messages: List[str] = []
        for name in self.WATCHED:
            self.create_subscription(convert.TOPICS[name], name,
                                     lambda msg, name=name: self.on_message(name, msg),
                                     qos.LISTENER)
        self.create_subscription(String, 'active_controller',
                                 lambda msg: self.active.append(msg.data), qos.LATCHED)

    def on_message(self, name: str, msg) -> None:
        try:
            if name == 'state':
                ns, p, w = convert.state_from_msg(msg)
                value = (p, w)
            elif name == 'torque':
                ns, value = convert.torque_from_msg(msg)
                self.latest_ns = max(self.latest_ns, ns)
                now = time.monotonic()
                self.torque_wall = [self.torque_wall[0] or now, now]
            else:
                ns = convert.stamp_to_ns(msg.header.stamp)
                value = (msg.vector.x, msg.vector.y, msg.vector.z)
        except ValueError as error:          # the nodes refuse it too; the run goes on
            self.bad_messages.append(f'{name}: {error}')
            return
        self.samples[name][ns] = value


@dataclass
class RunOutcome:
    """What a closed-loop run over DDS produced."""

    summary: dict
    samples: Dict[str, Dict[int, tuple]]
    active_controllers: List[str]
    exit_codes: Dict[str, int]
    log_dir: Path
    interrupted: bool = False
    messages: List[str] = field(default_factory=list)


def _node_command(node: str, params_files: List[str], ros_args: List[str]) -> List[str]:
    command = [sys.executable, '-m', f'pendulum3d_ros.nodes.{node}', '--ros-args']
    for path in params_files:
        command += ['--params-file', path]
    return command + ros_args


def _write_overrides(path: Path, scenario: config.Scenario, mode: str, listeners: int,
                     controller_values: dict, recorder: Optional[dict],
                     plant_values: dict) -> None:
    blocks = {
        'plant': {'duration': scenario.duration, 'integrator': scenario.integrator.value,
                  'mode': mode, 'wait_for_subscribers': listeners, **plant_values},
        '/**': {'dt': scenario.dt},
        'controller': dict(controller_values),
    }
    if recorder is not None:
        blocks['recorder'] = recorder
    path.write_text(yaml.safe_dump({node: {'ros__parameters': values}
                                    for node, values in blocks.items()}))


def _format_progress(t_sim: float, duration: float, wall: float) -> str:
    rtf = t_sim / wall if wall > 0 else 0.0
    return (f'\r  t = {t_sim:7.3f} / {duration:g} s sim   real-time factor {rtf:5.2f}   '
            f'{t_sim / duration * 100 if duration else 0:5.1f} %')


def run_closed_loop(scenario_name: str = 'upright', *, controller: Optional[str] = None,
                    mode: str = 'lockstep', duration: Optional[float] = None,
                    integrator: Optional[str] = None, dt: Optional[float] = None,
                    parameters: Optional[dict] = None, record: Optional[str] = None,
                    domain_id: Optional[int] = None, log_dir: Optional[str] = None,
                    settle_tol: float = 1e-3, progress: bool = True,
                    compression: str = 'none', plant_parameters: Optional[dict] = None,
                    during=None) -> RunOutcome:
    """
    Run one scenario through the real nodes over DDS and return its summary and samples.

    `plant_parameters` are extra plant parameters (e.g. {'torque_timeout': 30.0}).
    `during(monitor, elapsed_wall)` is called about 20 times a second while the plant runs
    (tests use it to switch the law mid-run).
    """
    scenario = config.load_scenario(scenario_name, controller=controller, integrator=integrator,
                                    dt=dt, duration=duration, parameters=parameters)
    env = rosenv.ros_environment(domain_id)
    domain = int(env['ROS_DOMAIN_ID'])
    logs = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='pendulum3d-run-'))
    logs.mkdir(parents=True, exist_ok=True)
    if record is not None and os.path.exists(record):
        raise LaunchError(f'recording {record} already exists: refusing to overwrite it')
    listeners = 2 + (record is not None)          # controller, monitor, recorder
    controller_values = {'controller': scenario.controller.kind.value, **(parameters or {})}
    recorder_values = None
    if record is not None:
        custom = {'scenario': scenario.name, 'controller': scenario.controller.kind.value,
                  'integrator': scenario.integrator.value, 'dt': repr(scenario.dt),
                  'duration': repr(scenario.duration), 'mode': mode,
                  'T_c': repr(scenario.controller.gptsmc.T_c), 'settle_tol': repr(settle_tol)}
        recorder_values = {'output': os.path.abspath(record), 'compression': compression,
                           'custom_data': [f'{k}={v}' for k, v in custom.items()]}
    overrides = logs / 'overrides.yaml'
    _write_overrides(overrides, scenario, mode, listeners, controller_values, recorder_values,
                     plant_parameters or {})
    params_files = [str(config.scenario_path(scenario_name)), str(overrides)]

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    monitor = Monitor(context)
    executor = make_executor(context)        # the nodes' executor: see nodes/common.py
    executor.add_node(monitor)
    processes: Dict[str, subprocess.Popen] = {}
    log_files = []
    outcome_messages: List[str] = []
    interrupted = False

    def start(node: str) -> None:
        log = open(logs / f'{node}.log', 'w')
        log_files.append(log)
        processes[node] = subprocess.Popen(_node_command(node, params_files, []), env=env,
                                           stdout=log, stderr=subprocess.STDOUT)

    def spin_until(predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            for node, proc in processes.items():
                if proc.poll() is not None:
                    raise LaunchError(f'{node} exited with {proc.returncode} while {what}; '
                                      f'see {logs / (node + ".log")}:\n'
                                      f'{_tail(logs / (node + ".log"))}')
            if time.monotonic() > deadline:
                raise LaunchError(f'timed out after {timeout:g} s {what}')
            executor.spin_once(timeout_sec=0.05)

    wall_start = wall_end = time.monotonic()
    try:
        start('controller')
        start('reference')
        spin_until(lambda: all(monitor.count_publishers(t) >= 1
                               for t in ('torque', 'x1', 's', 'command')),
                   READY_TIMEOUT, 'waiting for controller and reference')
        if record is not None:
            base = {t: monitor.count_subscribers(t) for t in _CONTROLLER_TOPICS}
            start('recorder')
            spin_until(lambda: all(monitor.count_subscribers(t) > base[t]
                                   for t in _CONTROLLER_TOPICS),
                       READY_TIMEOUT, 'waiting for the recorder to subscribe')
        start('plant')
        wall_start = time.monotonic()
        plant = processes['plant']
        last_print = 0.0
        while plant.poll() is None:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if during is not None:
                during(monitor, now - wall_start)
            if progress and now - last_print > 0.5 and monitor.latest_ns >= 0:
                print(_format_progress(monitor.latest_ns * 1e-9, scenario.duration,
                                       now - wall_start), end='', file=sys.stderr, flush=True)
                last_print = now
        wall_end = time.monotonic()
        # The last torques and diagnostics may still be in flight.
        last_ns = (step_count(scenario.duration, scenario.dt) - 1) * dt_nanoseconds(scenario.dt)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not all(
                last_ns in monitor.samples[name] for name in ('torque', 'x1', 's')):
            executor.spin_once(timeout_sec=0.05)
        if progress:
            print(_format_progress(monitor.latest_ns * 1e-9, scenario.duration,
                                   wall_end - wall_start), file=sys.stderr)
    except KeyboardInterrupt:
        interrupted = True
        wall_end = time.monotonic()
        outcome_messages.append('interrupted: ending the node set')
    finally:
        exit_codes = _stop_all(processes, order=('plant', 'controller', 'reference', 'recorder'))
        for log in log_files:
            log.close()
        executor.shutdown()
        monitor.destroy_node()
        rclpy.try_shutdown(context=context)

    for node, code in exit_codes.items():
        if code != 0:
            outcome_messages.append(f'{node} exited with {code}; see {logs / (node + ".log")}')
    summary = _summary(scenario, monitor, wall_end - wall_start, settle_tol)
    return RunOutcome(summary=summary, samples=monitor.samples,
                      active_controllers=list(monitor.active), exit_codes=exit_codes,
                      log_dir=logs, interrupted=interrupted, messages=outcome_messages)


def _stop_all(processes: Dict[str, subprocess.Popen], order) -> Dict[str, int]:
    """Send SIGINT in `order`, wait for each, kill what hangs; return the exit codes."""
    codes = {}
    for node in order:
        proc = processes.get(node)
        if proc is None:
            continue
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            codes[node] = proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[node] = proc.wait()
    return codes


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return '\n'.join(path.read_text().splitlines()[-lines:])
    except OSError:
        return ''


def _summary(scenario: config.Scenario, monitor: Monitor, wall: float,
             settle_tol: float) -> dict:
    summary = {'scenario': scenario.name, 'controller': scenario.controller.kind.value,
               'integrator': scenario.integrator.value, 'dt': scenario.dt,
               'duration': scenario.duration}
    samples = monitor.samples
    try:
        steps, metrics = metrics_from_stamped(samples['x1'], samples['s'], samples['torque'],
                                              scenario.controller.gptsmc.T_c, settle_tol)
    except ValueError as error:
        raise LaunchError(f'the run produced no data: {error}') from None
    first, last = monitor.torque_wall
    if first is not None and last > first:
        wall = last - first          # the loop itself, without start-up and discovery
    summary.update({'steps': steps, 'wall_time_s': wall})
    summary.update(metrics)
    return summary
