"""
Bring the node set up as separate processes (as `ros2 launch` would) and watch the run.

Each part does one job: `ros/node_set.py` says what runs and what each node is told (the overrides
file, which the launch file writes too); `ros/processes.py` starts the processes, notices one that
ends early and ends them all in order; `_LauncherSide` here is this process's side, the in-process
monitor (`nodes/monitor.py`: the controller's run summary as it goes, for the progress line; the
laws) and the live view; `ros/run_outcome.py` builds the summary and judges the exits from the
nodes' final reports, which they write as files (`ros/final_report.py`).

`run_node_set` sequences them: controller, reference and (optionally) viz first, until their
topics are discovered; it refuses to go on when another set is publishing on the same
domain; then the recorder, until it has subscribed; then the plant, which waits for its own
subscribers. The run ends when the plant has finished its duration, on Ctrl-C (the summary
of what ran), or as soon as any node exits early (named, with its log).
"""

from contextlib import contextmanager
import functools
import math
import os
from pathlib import Path
import signal
import sys
import tempfile
import threading
import time
from typing import List, Optional

from pendulum3d_ros.core.exceptions import Interrupted, Pendulum3dError
from pendulum3d_ros.core.simulation import dt_nanoseconds, step_count
from pendulum3d_ros.plumbing.run_spec import RunSpec
from pendulum3d_ros.plumbing.topic_table import published_by
from pendulum3d_ros.ros import environment
from pendulum3d_ros.ros.node_process.executor import make_executor
from pendulum3d_ros.ros.node_set import NodeSet
from pendulum3d_ros.ros.nodes.monitor import Monitor
from pendulum3d_ros.ros.processes import Processes, stop_signals, tail
from pendulum3d_ros.ros.progress import format_progress, ProgressLine
from pendulum3d_ros.ros.run_outcome import answered_summary, judge_exits, RunOutcome, summarize
import rclpy
from rclpy.signals import SignalHandlerOptions

READY_TIMEOUT = 60.0         # [s] for the set to discover each other
# [s] for the monitor to discover a set already running on the domain before the plant starts
# (discovery takes a few seconds on a loaded machine).
DISCOVERY_WINDOW = 3.0
# [s] the monitor's turn waits for a callback before it takes the per-step messages; shorter
# with the live view, whose batches go out each turn (its lag behind the loop, up to a turn).
TURN = 0.05
LIVE_TURN = 0.01
# [s] after the plant's end, for the last torques and diagnostics still in flight.
SETTLE = 5.0
# What controller and reference publish: the recorder must have subscribed before the plant
# starts, or the first samples would be missing from the bag.
_CONTROLLER_TOPICS = tuple(t.name for t in published_by('controller') + published_by('reference'))
_VIZ_TOPICS = tuple(t.name for t in published_by('viz'))


class LaunchError(Pendulum3dError, RuntimeError):
    """The node set could not be brought up or did not end cleanly."""


def run_closed_loop(spec: RunSpec, *, progress: bool = True, during=None) -> RunOutcome:
    """
    Run `spec` through the real nodes over DDS and return its summary.

    The set is `NodeSet.of(spec)` (`ros/node_set.py`, which the launch file builds its nodes
    from too) with this process's run monitor; `run_node_set` runs it. A duration of 0 runs
    until Ctrl-C (KeyboardInterrupt), then summarizes what ran.
    """
    return run_node_set(NodeSet.of(spec, monitor=True), progress=progress, during=during)


class _LauncherSide:
    """This process's side of a run: its rclpy context, the monitor and the live view."""

    def __init__(self, nodes: NodeSet, domain: int, foxglove_port: Optional[int]):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.monitor = Monitor(self.context, nodes.monitor_samples)
        self.executor = make_executor(self.context)     # the nodes' executor: see node_process/
        self.executor.add_node(self.monitor)
        self.bridge = None
        if foxglove_port is not None:
            from pendulum3d_ros.ros.foxglove import FoxgloveBridge
            self.bridge = FoxgloveBridge(self.context, foxglove_port)
            self.executor.add_node(self.bridge)
            print(f'pendulum3d run: Foxglove live at {self.bridge.url} (Foxglove: Open '
                  'connection, Foxglove WebSocket)', file=sys.stderr, flush=True)

    def turn(self) -> None:
        """One turn of the monitor: its callbacks, then the per-step messages waiting."""
        self.executor.spin_once(timeout_sec=TURN if self.bridge is None else LIVE_TURN)
        self.monitor.take()
        if self.bridge is not None:
            self.bridge.take()

    def spin_until(self, processes: Processes, predicate, timeout: float, what: str) -> None:
        """Turn until `predicate()`; LaunchError if a process ends or `timeout` passes."""
        deadline = time.monotonic() + timeout
        while not predicate():
            problem = processes.problem()
            if problem:
                raise LaunchError(f'{problem}\n(while {what})')
            if time.monotonic() > deadline:
                raise LaunchError(f'timed out after {timeout:g} s {what}')
            self.turn()

    def wait_for_viewer(self, limit: float) -> None:
        """Turn until a WebSocket client has subscribed, `limit` s at most; say so."""
        say = functools.partial(print, 'pendulum3d run:', file=sys.stderr, flush=True)
        say(f'waiting for a viewer to subscribe at {self.bridge.url}'
            + ('' if math.isinf(limit) else f' (at most {limit:g} s)')
            + ': the run starts then')
        deadline = time.monotonic() + limit
        while not self.bridge.subscribed():
            if time.monotonic() > deadline:
                say(f'no viewer after {limit:g} s: starting the run')
                return
            self.turn()
        say('a viewer has subscribed: starting the run')

    def foreign_set(self, own_plant: bool) -> str:
        """Describe publishers on the loop topics that are not this set's (before the plant)."""
        m = self.monitor
        extra = {'state': m.count_publishers('state') - own_plant,
                 '/clock': m.count_publishers('/clock') - own_plant,
                 'torque': m.count_publishers('torque') - 1,
                 'command': m.count_publishers('command') - 1}
        return ', '.join(f'{n} other publisher(s) of {t}' for t, n in extra.items() if n > 0)

    def close(self) -> None:
        """End the executor, the live view, the monitor and the context."""
        self.executor.shutdown()
        if self.bridge is not None:
            self.bridge.close()
            self.bridge.destroy_node()
        self.monitor.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _interrupt(signum, frame):
    stop_signals.append(signum)
    raise KeyboardInterrupt


@contextmanager
def _interruptible():
    """
    Let Ctrl-C and `kill` (SIGTERM) end the run as KeyboardInterrupt, also in a background job.

    A background job inherits SIGINT ignored (and Python then installs no KeyboardInterrupt
    for it). Only the main thread can set handlers: elsewhere nothing changes.
    """
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {signum: signal.signal(signum, _interrupt)
                    for signum in (signal.SIGINT, signal.SIGTERM)}
    stop_signals.clear()
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _bring_up(nodes: NodeSet, processes: Processes, watch: _LauncherSide, domain: int) -> None:
    """Start the set's processes in order, each once the ones before it are discovered."""
    started = time.monotonic()

    def no_other_set() -> bool:
        foreign = watch.foreign_set(own_plant=nodes.composed)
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
    watch.spin_until(processes, lambda: no_other_set() and all(
        watch.monitor.count_publishers(t) >= 1 for t in awaited),
        READY_TIMEOUT, 'waiting for controller and reference')
    # Another set is seen DISCOVERY_WINDOW after the monitor joins, and before our own
    # nodes (started after it, still importing) have heard of it.
    watch.spin_until(processes, lambda: no_other_set() and time.monotonic() - started
                     > DISCOVERY_WINDOW, READY_TIMEOUT, 'looking for another set on the domain')
    if 'recorder' in executables:
        recorded = _CONTROLLER_TOPICS + (_VIZ_TOPICS if nodes.viz else ())
        base = {t: watch.monitor.count_subscribers(t) for t in recorded}
        processes.start('recorder')
        watch.spin_until(processes, lambda: all(watch.monitor.count_subscribers(t) > base[t]
                                                for t in recorded),
                         READY_TIMEOUT, 'waiting for the recorder to subscribe')
    if 'plant' in executables:
        processes.start('plant')


def _watch_until_driver_ends(nodes: NodeSet, processes: Processes, watch: _LauncherSide, line,
                             during, wall_start: float, messages: List[str]) -> None:
    """Turn the monitor until the driver ends (or another process ends early: `messages`)."""
    scenario, monitor = nodes.scenario, watch.monitor
    driver = processes.running[nodes.driver]
    while driver.poll() is None:
        problem = processes.problem()
        if problem:
            messages.append(problem)
            return
        watch.turn()
        now = time.monotonic()
        if monitor.latest_ns < 0 and now - wall_start > READY_TIMEOUT:
            log = processes.log(nodes.driver)
            raise LaunchError(f'no torque within {READY_TIMEOUT:g} s of starting the plant; '
                              f'see {log}:\n{tail(log)}')
        if during is not None:
            during(monitor, now - wall_start)
        if line and monitor.latest_ns >= 0:
            line.show(format_progress(monitor.latest_ns * 1e-9, scenario.duration,
                                      now - wall_start))


def _settle(nodes: NodeSet, watch: _LauncherSide) -> None:
    """Wait for the controller's summary of the last steps still in flight after the end."""
    scenario = nodes.scenario
    dt_ns = dt_nanoseconds(scenario.dt)
    last_ns = (step_count(scenario.duration, scenario.dt) - 1) * dt_ns
    period_ns = scenario.values['controller']['plot_period'] * dt_ns    # how often it is sent
    deadline = time.monotonic() + SETTLE
    while time.monotonic() < deadline and watch.monitor.latest_ns < last_ns - last_ns % period_ns:
        watch.turn()


def run_node_set(nodes: NodeSet, *, progress: bool = True, during=None) -> RunOutcome:
    """
    Bring `nodes` up as processes, watch the run with the monitor, end the set; summarize.

    `nodes` must have its `monitor` set: the plant waits for this process's monitor.
    `during(monitor, elapsed_wall)` is called about 20 times a second while the plant runs
    (tests use it to switch the law mid-run). The spec's `foxglove_port` serves the set's
    topics live to Foxglove on 127.0.0.1 (`ros/foxglove.py`, 0: a free port); with its
    `wait_for_viewer` (s, inf: no limit) the set starts only once a WebSocket client has
    subscribed, or that long has passed, said on stderr, so a viewer sees the run from its
    start. Its `logs` hold the node logs, the run's overrides and the nodes' final reports
    (default: a new temporary folder).
    """
    spec = nodes.spec
    spec.check_new_recording()
    domain = environment.apply_to_this_process(spec.domain)     # the monitor's, too
    logs = Path(spec.logs) if spec.logs else Path(tempfile.mkdtemp(prefix='pendulum3d-run-'))
    logs.mkdir(parents=True, exist_ok=True)
    processes = Processes(logs, dict(os.environ), nodes.params_files(nodes.write_overrides(logs)),
                          nodes.driver)
    stale = environment.remove_stale_shared_memory()      # left by killed nodes
    if progress:
        print(f'pendulum3d run: ROS_DOMAIN_ID={domain}, node logs in {logs}'
              + (f'; removed {stale} stale Fast DDS shared-memory files' if stale else ''),
              file=sys.stderr)
    messages: List[str] = []
    interrupted = False
    line = None                    # the progress line, while the plant runs
    wall_start = wall_end = time.monotonic()
    with _interruptible():
        watch = _LauncherSide(nodes, domain, spec.foxglove_port)
        try:
            if spec.wait_for_viewer is not None:
                watch.wait_for_viewer(spec.wait_for_viewer)
            _bring_up(nodes, processes, watch, domain)
            wall_start = time.monotonic()
            line = ProgressLine() if progress else None
            _watch_until_driver_ends(nodes, processes, watch, line, during, wall_start, messages)
            wall_end = time.monotonic()
            if not messages:
                _settle(nodes, watch)
            if line:
                line.close(format_progress(watch.monitor.latest_ns * 1e-9,
                                           nodes.scenario.duration, wall_end - wall_start))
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
            watch.close()

    reports = processes.final_reports()
    notes = judge_exits(exit_codes, killed, interrupted, messages, logs, reports)
    monitor = watch.monitor
    answered = answered_summary(reports, monitor)
    if answered is None and interrupted and not messages:
        raise Interrupted('interrupted before the run started: nothing ran')
    if answered is None:
        raise LaunchError('\n'.join(messages + [
            'the run produced no data: the controller answered no state; '
            f'see the node logs in {logs}']))
    wall = answered.wall_time_s or wall_end - wall_start
    return RunOutcome(report=summarize(nodes, answered, monitor, reports, wall),
                      samples=monitor.samples, active_controllers=list(monitor.active),
                      exit_codes=exit_codes, log_dir=logs, interrupted=interrupted,
                      messages=messages, notes=notes, reports=reports)
