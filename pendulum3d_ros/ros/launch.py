"""
Bring the node set up as separate processes (as `ros2 launch` would) and watch the run.

The set and what each node is told come from `ros/node_set.py`, which the launch file uses
too. `run_node_set` starts the installed controller, reference and (optionally) viz and
recorder executables (`_Processes`), waits until their topics are discovered, refuses to go on
when another set is publishing on the same domain, then starts the plant, which waits for its
own subscribers. The in-process monitor (`nodes/monitor.py`) summarizes what travels over DDS
and shows progress (sim time, real-time factor). The run ends when the plant has finished its
duration, on Ctrl-C (the summary of what ran), or as soon as any node exits early (named,
with its log); the others are then ended with SIGINT (`_stop_all`), and `_judge_exits` says
which exits fail the run.
"""

import ctypes
from dataclasses import dataclass, field
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Dict, List, Optional

from pendulum3d_ros.core.exceptions import Interrupted, Pendulum3dError
from pendulum3d_ros.core.simulation import describe, dt_nanoseconds, step_count
from pendulum3d_ros.core.summary import law_list, RunSummary
from pendulum3d_ros.core.topics import published_by
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.node_main import make_executor, normal_scheduling
from pendulum3d_ros.ros.node_set import NodeSet, OVERRIDES, STOP_TIMEOUT
from pendulum3d_ros.ros.nodes.monitor import Monitor
import rclpy
from rclpy.signals import SignalHandlerOptions

READY_TIMEOUT = 60.0         # [s] for the set to discover each other
# [s] for the monitor to discover a set already running on the domain (2-2.5 s measured on
# the loaded 2-core machine) before the plant starts.
DISCOVERY_WINDOW = 3.0
_PR_SET_PDEATHSIG = 1
# [s] the monitor's turn waits for a callback before it takes the per-step messages; shorter
# with the live view, whose batches go out each turn (its lag behind the loop, up to a turn).
TURN = 0.05
LIVE_TURN = 0.01
_FINAL_REPORT = re.compile(r'\[([\w.]+)\]: final report: (\{.*\})')
#: The plant's real-time figures, `RunOutcome.summary['realtime']` (with the scheduling the
#: plant's process ran under, e.g. 'SCHED_FIFO 10').
REALTIME_KEYS = ('steps', 'on_time', 'late', 'missing', 'latency_p50_ms', 'latency_p99_ms',
                 'steps_per_s_wall', 'scheduling')
# What controller and reference publish: the recorder must have subscribed before the plant
# starts, or the first samples would be missing from the bag.
_CONTROLLER_TOPICS = tuple(t.name for t in published_by('controller') + published_by('reference'))
_VIZ_TOPICS = tuple(t.name for t in published_by('viz'))


class LaunchError(Pendulum3dError, RuntimeError):
    """The node set could not be brought up or did not end cleanly."""


#: Nodes whose process runs on idle CPU time (node_main.run_in_background): lifted to normal
#: scheduling to stop, and one that still does not stop in time is killed without failing the
#: run (it holds nothing the run needs).
BACKGROUND = ('viz',)
#: The order the set is ended in: the loop first, the recorder last (it takes what is still
#: arriving before it closes the bag).
STOP_ORDER = ('plant', 'composed', 'controller', 'reference', 'viz', 'recorder')
#: Exit codes of a node ended by the interruption itself (its signal before rclpy's handlers).
_INTERRUPTED_CODES = (0, -signal.SIGINT, -signal.SIGTERM)


@dataclass
class RunOutcome:
    """What a closed-loop run over DDS produced."""

    summary: dict
    samples: Dict[str, Dict[int, tuple]]
    active_controllers: List[str]
    exit_codes: Dict[str, int]
    log_dir: Path
    interrupted: bool = False
    messages: List[str] = field(default_factory=list)     # what went wrong: the run fails
    notes: List[str] = field(default_factory=list)        # worth saying, not a failure


def _node_command(node: str, params_files: List[str]) -> List[str]:
    command = [str(environment.executable(node)), '--ros-args']
    for path in params_files:
        command += ['--params-file', path]
    return command


class _Processes:
    """The set's processes, each with the run's params files and a log file of its own."""

    def __init__(self, logs: Path, env: dict, params_files: List[str], driver: str):
        self.logs = logs
        self.env = env
        self.params_files = params_files
        self.driver = driver                 # the process whose end (0) ends the run
        self.running: Dict[str, subprocess.Popen] = {}
        self._log_files = []

    def log(self, node: str) -> Path:
        return self.logs / f'{node}.log'

    def start(self, node: str) -> None:
        command = _node_command(node, self.params_files)
        log = open(self.log(node), 'w')
        log.write('$ ' + ' '.join(command) + '\n')
        log.flush()
        self._log_files.append(log)
        self.running[node] = subprocess.Popen(command, env=self.env, stdout=log,
                                              stderr=subprocess.STDOUT,
                                              preexec_fn=_end_with_parent)

    def problem(self) -> Optional[str]:
        """Describe the first process that has ended early (with its log's tail), if any."""
        for node, proc in self.running.items():
            if proc.poll() is not None and not (node == self.driver and proc.returncode == 0):
                return (f'{node} exited with {proc.returncode}; see {self.log(node)}:'
                        f'\n{_tail(self.log(node))}')
        return None

    def stop(self):
        """End every process in STOP_ORDER (see `_stop_all`); return (exit codes, killed)."""
        try:
            return _stop_all(self.running, STOP_ORDER)
        finally:
            for log in self._log_files:
                log.close()


def _format_progress(t_sim: float, duration: float, wall: float) -> str:
    rtf = t_sim / wall if wall > 0 else 0.0
    if not duration:
        return f'  t = {t_sim:7.3f} s sim (until Ctrl-C)   real-time factor {rtf:5.2f}'
    return (f'  t = {t_sim:7.3f} / {duration:g} s sim   real-time factor {rtf:5.2f}   '
            f'{t_sim / duration * 100:5.1f} %')


class ProgressLine:
    """
    The run's progress on `stream`, written by a thread of its own.

    On a terminal one line redrawn every 0.5 s; otherwise (a log file, a pipe) a line every
    30 s. A write that blocks (a pipe nobody reads) stalls this thread only, never the
    monitor: the monitor reads the loop's per-step topics, and a monitor stuck in a write
    had taken real time from 74 % of the steps on time to 1 %.
    """

    def __init__(self, stream=sys.stderr, period: Optional[float] = None):
        self.stream = stream
        self.tty = stream.isatty()
        self.period = period or (0.5 if self.tty else 30.0)
        self.text = None
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._write, name='progress', daemon=True)
        self.thread.start()

    def show(self, text: str) -> None:
        self.text = text

    def _write(self) -> None:
        while not self.stop.wait(self.period):
            if self.text is not None:
                self.stream.write(f'\r{self.text}' if self.tty else f'{self.text}\n')
                self.stream.flush()

    def close(self, text: Optional[str] = None) -> None:
        """Stop the thread (it may stay blocked in a write); write `text` as the last line."""
        self.stop.set()
        self.thread.join(timeout=1.0)
        if text is not None:
            print(f'\r{text}' if self.tty else text, file=self.stream)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _end_with_parent() -> None:
    """In a node's process: be sent SIGTERM when the launcher dies (Linux prctl)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass                             # not Linux: a killed launcher leaves its nodes


def _foreign_set(monitor: Monitor, own_plant: bool) -> str:
    """Describe publishers on the loop topics that are not this set's (before the plant)."""
    extra = {'state': monitor.count_publishers('state') - own_plant,
             '/clock': monitor.count_publishers('/clock') - own_plant,
             'torque': monitor.count_publishers('torque') - 1,
             'command': monitor.count_publishers('command') - 1}
    return ', '.join(f'{n} other publisher(s) of {t}' for t, n in extra.items() if n > 0)


def run_closed_loop(scenario_name: str = 'upright', *, controller: Optional[str] = None,
                    mode: str = 'lockstep', duration: Optional[float] = None,
                    integrator: Optional[str] = None, dt: Optional[float] = None,
                    parameters: Optional[dict] = None, record: Optional[str] = None,
                    domain_id: Optional[int] = None, log_dir: Optional[str] = None,
                    settle_tol: float = 1e-3, progress: bool = True,
                    compression: str = 'none', plant_parameters: Optional[dict] = None,
                    keep_samples: bool = False, composed: bool = False,
                    during=None, max_bag_size: int = 0,
                    max_bag_duration: float = 0.0, viz: bool = False,
                    foxglove_port: Optional[int] = None,
                    realtime_priority: int = 0, rate: float = 0.0) -> RunOutcome:
    """
    Run one scenario through the real nodes over DDS and return its summary.

    The set is `NodeSet.load` of the scenario and these options (`ros/node_set.py`, which the
    launch file builds its nodes from too); `run_node_set` runs it. `duration` 0 runs until
    Ctrl-C (KeyboardInterrupt), then summarizes what ran. `plant_parameters` are extra plant
    parameters (e.g. {'torque_timeout': 30.0}). `composed` runs controller, reference and plant
    as one process (`nodes/composed.py`). `keep_samples` keeps every sample the monitor sees
    (`RunOutcome.samples`; memory grows with the run). `max_bag_size` (bytes) and
    `max_bag_duration` (s) split the recording as ``ros2 bag record`` does (0: never).
    `viz` starts the viz node (markers and transform for a 3D view, recorded like the rest).
    `realtime_priority` > 0 runs plant and controller under SCHED_FIFO at that priority
    (node_main.run_at_realtime_priority; 0: normal scheduling). `rate` > 0 paces lockstep to
    at most `rate` x wall time (the plant's `rate`, `core.pacing`; 0: as fast as possible);
    real time refuses it. With `foxglove_port` the loop stays in lockstep within
    `node_set.LIVE_WINDOW_S` of the live view. The other arguments are `run_node_set`'s.
    """
    nodes = NodeSet.load(scenario_name, controller=controller, integrator=integrator, dt=dt,
                         duration=duration, parameters=parameters, mode=mode, record=record,
                         viz=viz, composed=composed, settle_tol=settle_tol,
                         compression=compression, max_bag_size=max_bag_size,
                         max_bag_duration=max_bag_duration,
                         realtime_priority=realtime_priority, rate=rate,
                         live_view=foxglove_port is not None, monitor=True,
                         monitor_samples=keep_samples,
                         plant_parameters=dict(plant_parameters or {}))
    return run_node_set(nodes, domain_id=domain_id, log_dir=log_dir, progress=progress,
                        during=during, foxglove_port=foxglove_port)


def run_node_set(nodes: NodeSet, *, domain_id: Optional[int] = None,
                 log_dir: Optional[str] = None, progress: bool = True, during=None,
                 foxglove_port: Optional[int] = None) -> RunOutcome:
    """
    Bring `nodes` up as processes, watch the run with the monitor, end the set; summarize.

    `nodes` must have its `monitor` set: the plant waits for this process's monitor.
    `during(monitor, elapsed_wall)` is called about 20 times a second while the plant runs
    (tests use it to switch the law mid-run). `foxglove_port` serves the set's topics live to
    Foxglove on 127.0.0.1 (`ros/foxglove.py`, 0: a free port). `log_dir` holds the node logs
    and the run's overrides (default: a new temporary folder).
    """
    scenario, record = nodes.scenario, nodes.record
    domain = environment.apply_to_this_process(domain_id)     # the monitor's, too
    logs = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='pendulum3d-run-'))
    logs.mkdir(parents=True, exist_ok=True)
    if record is not None and os.path.exists(record):
        raise LaunchError(f'recording {record} already exists: refusing to overwrite it')
    processes = _Processes(logs, dict(os.environ), nodes.params_files(nodes.write_overrides(logs)),
                           nodes.driver)
    stale = environment.remove_stale_shared_memory()      # left by killed nodes
    if progress:
        print(f'pendulum3d run: ROS_DOMAIN_ID={domain}, node logs in {logs}'
              + (f'; removed {stale} stale Fast DDS shared-memory files' if stale else ''),
              file=sys.stderr)

    previous_handlers = {}
    if threading.current_thread() is threading.main_thread():
        # Ctrl-C ends the run even when started as a background job, which inherits SIGINT
        # ignored (and Python then installs no KeyboardInterrupt for it); `kill` (SIGTERM)
        # ends it as Ctrl-C does: nodes stopped in order, summary written.
        previous_handlers = {
            signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
            signal.SIGTERM: signal.signal(signal.SIGTERM, _interrupt)}
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain,
               signal_handler_options=SignalHandlerOptions.NO)
    summary = RunSummary(scenario.controller.gptsmc.T_c, nodes.settle_tol)
    monitor = Monitor(context, summary, nodes.monitor_samples)
    executor = make_executor(context)        # the nodes' executor: see node_main.py
    executor.add_node(monitor)
    messages: List[str] = []
    interrupted = False
    line = None                    # the progress line, while the plant runs

    def turn() -> None:
        """One turn of the monitor: its callbacks, then the per-step messages waiting."""
        executor.spin_once(timeout_sec=TURN if bridge is None else LIVE_TURN)
        monitor.take()
        if bridge is not None:
            bridge.take()

    def spin_until(predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            problem = processes.problem()
            if problem:
                raise LaunchError(f'{problem}\n(while {what})')
            if time.monotonic() > deadline:
                raise LaunchError(f'timed out after {timeout:g} s {what}')
            turn()

    wall_start = wall_end = time.monotonic()
    bridge = None
    try:
        if foxglove_port is not None:
            from pendulum3d_ros.ros.foxglove import FoxgloveBridge
            bridge = FoxgloveBridge(context, foxglove_port)
            executor.add_node(bridge)
            print(f'pendulum3d run: Foxglove live at {bridge.url} (Foxglove: Open connection, '
                  'Foxglove WebSocket)', file=sys.stderr, flush=True)
        monitor_start = time.monotonic()

        def no_other_set() -> bool:
            foreign = _foreign_set(monitor, own_plant=nodes.composed)
            if foreign:
                raise LaunchError(f'another node set is running on ROS_DOMAIN_ID={domain} '
                                  f'({foreign}): stop it, or run on another domain '
                                  '(--domain-id N or ROS_DOMAIN_ID)')
            return True

        executables = nodes.executables()
        for node in executables:
            if node not in ('recorder', 'plant'):
                processes.start(node)
        awaited = ('torque', 'x1', 's', 'command') + (_VIZ_TOPICS if nodes.viz else ())
        spin_until(lambda: no_other_set() and all(monitor.count_publishers(t) >= 1
                                                  for t in awaited),
                   READY_TIMEOUT, 'waiting for controller and reference')
        # Another set is seen DISCOVERY_WINDOW after the monitor joins, and before our own
        # nodes (started after it, still importing) have heard of it.
        spin_until(lambda: no_other_set() and time.monotonic() - monitor_start
                   > DISCOVERY_WINDOW, READY_TIMEOUT, 'looking for another set on the domain')
        if 'recorder' in executables:
            recorded = _CONTROLLER_TOPICS + (_VIZ_TOPICS if nodes.viz else ())
            base = {t: monitor.count_subscribers(t) for t in recorded}
            processes.start('recorder')
            spin_until(lambda: all(monitor.count_subscribers(t) > base[t] for t in recorded),
                       READY_TIMEOUT, 'waiting for the recorder to subscribe')
        if 'plant' in executables:
            processes.start('plant')
        wall_start = time.monotonic()
        plant = processes.running[nodes.driver]
        line = ProgressLine() if progress else None
        while plant.poll() is None:
            problem = processes.problem()
            if problem:
                messages.append(problem)
                break
            turn()
            now = time.monotonic()
            if monitor.latest_ns < 0 and now - wall_start > READY_TIMEOUT:
                log = processes.log('plant')
                raise LaunchError(f'no torque within {READY_TIMEOUT:g} s of starting the plant; '
                                  f'see {log}:\n{_tail(log)}')
            if during is not None:
                during(monitor, now - wall_start)
            if line and monitor.latest_ns >= 0:
                line.show(_format_progress(monitor.latest_ns * 1e-9, scenario.duration,
                                           now - wall_start))
        wall_end = time.monotonic()
        if not messages:
            # The last torques and diagnostics may still be in flight.
            last_ns = ((step_count(scenario.duration, scenario.dt) - 1)
                       * dt_nanoseconds(scenario.dt))
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline and monitor.join.newest < last_ns:
                turn()
        if line:
            line.close(_format_progress(monitor.latest_ns * 1e-9, scenario.duration,
                                        wall_end - wall_start))
    except KeyboardInterrupt:
        interrupted = True
        wall_end = time.monotonic()
        if line:
            line.close()
        print('\npendulum3d run: interrupted, ending the node set', file=sys.stderr)
    finally:
        if line:
            line.close()
        exit_codes, killed = processes.stop()
        executor.shutdown()
        if bridge is not None:
            bridge.close()
            bridge.destroy_node()
        monitor.destroy_node()
        rclpy.try_shutdown(context=context)
        for signum, handler in previous_handlers.items():
            signal.signal(signum, handler)

    notes = _judge_exits(processes, exit_codes, killed, interrupted, messages)
    if not summary.steps and interrupted and not messages:
        raise Interrupted('interrupted before the run started: nothing ran')
    if not summary.steps:
        raise LaunchError('\n'.join(messages + [
            'the run produced no data: no control step with x1, s and torque all present; '
            f'see the node logs in {logs}']))
    first, last = monitor.torque_wall
    wall = last - first if first is not None and last > first else wall_end - wall_start
    reports = {**final_reports(processes.log('controller')),
               **final_reports(processes.log(nodes.driver))}
    plant = reports.get('plant')
    result = summary.summary(**describe(scenario), wall_time_s=wall,
                             laws=_laws(reports.get('controller'), monitor.active),
                             unjoined=monitor.join.unjoined(_plant_states(plant, scenario)))
    if nodes.mode == 'realtime':
        result['realtime'] = plant and {key: plant[key] for key in REALTIME_KEYS}
    if nodes.rate and plant and plant.get('paced'):
        result['paced'] = plant['paced']
    return RunOutcome(summary=result,
                      samples=monitor.samples, active_controllers=list(monitor.active),
                      exit_codes=exit_codes, log_dir=logs, interrupted=interrupted,
                      messages=messages, notes=notes)


def _judge_exits(processes: _Processes, exit_codes: Dict[str, int], killed: List[str],
                 interrupted: bool, messages: List[str]) -> List[str]:
    """
    Add to `messages` the exits and the recorder's losses that fail the run; return the notes.

    A background node killed for not stopping in time is a note, and so is a node ended by
    the interruption itself.
    """
    notes = []
    for node, code in exit_codes.items():
        if node in killed and node in BACKGROUND:
            notes.append(f'{node} did not stop within {STOP_TIMEOUT:g} s (it runs on idle CPU '
                         'time only, and the machine is busy): killed')
        elif code != 0 and not (interrupted and code in _INTERRUPTED_CODES) and not any(
                m.startswith(f'{node} exited') for m in messages):
            messages.append(f'{node} exited with {code}; see {processes.log(node)}')
    if 'recorder' in processes.running:
        lost = (final_reports(processes.log('recorder')).get('recorder') or {}).get('lost')
        if lost:
            messages.append(f'the recorder lost {sum(lost.values())} messages ('
                            + ', '.join(f'{topic} {n}' for topic, n in sorted(lost.items()))
                            + f'): the bag is not complete; see {processes.log("recorder")}')
    return notes


def _laws(controller: Optional[dict], names: List[str]) -> List[dict]:
    """
    Return the summary's `laws`: the controller's (the step each law answered first), exact.

    Without its final report (it was killed) the names the monitor saw on active_controller,
    the first from 0 s and the others from an unknown time (None).
    """
    if controller and controller.get('laws'):
        return law_list((ns, name) for ns, name in controller['laws'])
    return law_list((0 if i == 0 else None, name) for i, name in enumerate(names))


def _plant_states(plant: Optional[dict], scenario) -> Optional[int]:
    """Return how many states the plant published (stamps 0 ... n - 1), None if unknown."""
    if not plant or plant.get('last_state_ns', -1) < 0:
        return None
    return plant['last_state_ns'] // dt_nanoseconds(scenario.dt) + 1


def _stop_all(processes: Dict[str, subprocess.Popen], order):
    """Send SIGINT in `order`, wait for each, kill what hangs; return (exit codes, killed)."""
    codes, killed = {}, []
    for node in order:
        proc = processes.get(node)
        if proc is None:
            continue
        if proc.poll() is None:
            if node in BACKGROUND:
                normal_scheduling(proc.pid)     # or it may get no CPU time to stop
            proc.send_signal(signal.SIGINT)
        try:
            codes[node] = proc.wait(timeout=STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            codes[node] = proc.wait()
            killed.append(node)
    return codes, killed


def node_pids(log_dir) -> Dict[str, int]:
    """
    Return {node: pid} of the live nodes a run with its logs in `log_dir` started.

    Read from /proc: a node's command line names the run's OVERRIDES file, and its executable
    (``lib/pendulum3d_ros/NODE``) is the interpreter's first argument.
    """
    overrides = str(Path(log_dir) / OVERRIDES).encode()
    found = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if overrides in argv:
            found[argv[1].decode().rsplit('/', 1)[-1]] = int(entry.name)
    return found


def final_reports(log: Path) -> Dict[str, dict]:
    """Return {node: figures} of the `[node]: final report: {...}` lines of a node's log."""
    found = {}
    try:
        text = log.read_text(errors='replace')
    except OSError:
        return found
    for match in _FINAL_REPORT.finditer(text):
        try:
            found[match.group(1)] = json.loads(match.group(2))
        except ValueError:
            pass                         # a line cut off by a kill
    return found


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return '\n'.join(path.read_text().splitlines()[-lines:])
    except OSError:
        return ''
