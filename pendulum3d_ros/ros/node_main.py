"""What every node of the set shares: the Jazzy main() shape and a completion future."""

import ctypes
import faulthandler
import gc
import os
import signal
import sys
import threading
import time

from pendulum3d_ros.bag.schema import leading_stamp_ns
from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.exceptions import BagError, Pendulum3dError
from pendulum3d_ros.core.flow import newest_common_ns
from pendulum3d_ros.core.topics import PROGRESS_TOPIC
from pendulum3d_ros.ros import environment, qos
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from std_msgs.msg import Header

#: Set by a launcher of the package's own (`pendulum3d run`) to its pid: see end_with_launcher.
LAUNCHER_ENV = 'PENDULUM3D_LAUNCHER_PID'
_PR_SET_PDEATHSIG = 1                   # linux/prctl.h
#: This process's parent as this module was imported: its launcher, unless that already died.
_PARENT_AT_IMPORT = os.getppid()
# How long one spin_once may wait before the loop checks `done` again [s].
SPIN_PERIOD = 0.1
#: [s] a node may take to end once stopped (a signal, or its spin done): see `bound_the_end`.
END_TIMEOUT = 10.0


def make_executor(context=None):
    """
    Return the executor every node of the set (and the launcher's monitor) spins with.

    rclpy's EventsExecutor (experimental in Jazzy, callbacks dispatched from rmw events in C++)
    rather than the SingleThreadedExecutor, which rebuilds a wait set in Python for every
    callback: with it the lockstep loop runs about twice as many steps per second, each node
    at about half the CPU per step (benchmarks/lockstep.py). Spin it with `spin_once(timeout)`
    in a loop (see `spin_until_done`): in rclpy 7.1.6 its `spin()` runs no callback at all and
    holds the GIL until the process is killed.
    """
    return EventsExecutor(context=context)


def spin_until_done(executor, done: Future) -> None:
    """Run callbacks until `done` is set; ExternalShutdownException once asked to stop."""
    while not done.done():
        stop_if_asked()
        executor.spin_once(timeout_sec=SPIN_PERIOD)


class PolledReaders:
    """
    Mixin of a node whose readers in `self.polled` ({key: subscription}) no executor dispatches.

    The recorder and the run monitor empty them in batches (`take_waiting`): a wake-up per
    batch instead of a callback per message. Set `polled` before Node's __init__, which reads
    `subscriptions`.

    Both are listeners that must see every sample: after each batch they report how far they
    have taken the per-step topics (`report_progress`), which the lockstep plant waits for
    (core.flow). `took(key, data)` notes the newest message of a reader.
    """

    polled: dict
    _per_step = frozenset()
    _newest = None
    _progress_sent = (None, 0.0)     # (ns, monotonic time) of the last progress report
    #: [s] between two reports of unchanged progress: how the plant learns of a new listener.
    PROGRESS_PERIOD = 0.5

    @property
    def subscriptions(self):
        """Return the subscriptions an executor dispatches: not the polled ones."""
        polled = set(self.polled.values())
        return (s for s in super().subscriptions if s not in polled)

    def init_progress(self, per_step_keys) -> None:
        """Report progress on the keys of `polled` that are per-step topics (`PER_STEP`)."""
        self._per_step = frozenset(per_step_keys)
        self._newest = {}
        self._progress_pub = self.create_publisher(Header, PROGRESS_TOPIC, qos.PROGRESS)

    def took(self, key, data: bytes) -> None:
        """Note `data` as the newest message taken from reader `key`."""
        if key in self._per_step:
            self._newest[key] = data

    def report_progress(self) -> None:
        """Publish the newest step held on every per-step topic that has a publisher."""
        if self._newest is None:
            return
        newest = []
        for key in self._per_step:
            subscription = self.polled.get(key)
            if subscription is not None and subscription.get_publisher_count() > 0:
                data = self._newest.get(key)
                newest.append(-1 if data is None else _stamp_or_none(data))
        ns = newest_common_ns(n for n in newest if n is not None)
        now = time.monotonic()
        if ns is None or (ns == self._progress_sent[0]
                          and now - self._progress_sent[1] < self.PROGRESS_PERIOD):
            return
        self._progress_sent = (ns, now)
        msg = Header(frame_id=self.get_fully_qualified_name())
        # -1 ns (sec -1, nanosec 999999999) when nothing was taken yet: before t = 0.
        msg.stamp.sec, msg.stamp.nanosec = divmod(ns, 1_000_000_000)
        self._progress_pub.publish(msg)


def _stamp_or_none(data: bytes):
    try:
        return leading_stamp_ns(data)
    except BagError:
        return None


def take_waiting(subscription):
    """Yield (message, info) of every message waiting in `subscription`'s reader."""
    with subscription.handle:
        while (taken := subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)) is not None:
            yield taken


_MALLOC_TRIM = getattr(ctypes.CDLL(None), 'malloc_trim', None)     # glibc's


def return_free_memory() -> None:
    """Give the free memory of every heap back to the system (malloc_trim; elsewhere no-op)."""
    if _MALLOC_TRIM is not None:
        _MALLOC_TRIM(0)


def end_with_launcher() -> None:
    """
    Be sent SIGTERM when the process that started this one dies, by any signal (Linux only).

    The kernel's parent-death signal (prctl PR_SET_PDEATHSIG): a node started by `ros2 launch`
    or `pendulum3d run` then ends through its SIGTERM handler (the recorder finishing its bag)
    even when its launcher is killed with SIGKILL, or ends on SIGTERM without passing it on
    (upstream launch does so). The signal comes when the launcher's thread that started the
    node ends: launchers start their processes from the thread that lives as long as they do.
    A launcher that died before the request is no longer this process's parent (LAUNCHER_ENV,
    else the parent at this module's import): the process then ends at once, exit code 143.
    """
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return                          # not Linux: a killed launcher leaves its nodes
    if prctl(_PR_SET_PDEATHSIG, signal.SIGTERM) != 0:
        return
    launcher = os.environ.get(LAUNCHER_ENV, '')
    launcher = int(launcher) if launcher.isdigit() else _PARENT_AT_IMPORT
    if os.getppid() != launcher:
        print(f'[{os.path.basename(sys.argv[0])}] its launcher (pid {launcher}) has ended: '
              'not starting', file=sys.stderr)
        raise SystemExit(128 + signal.SIGTERM)


def start_node_process() -> None:
    """Do what every node's process does first: end with its launcher, loopback DDS, dumps."""
    end_with_launcher()
    environment.apply_to_this_process()     # loopback DDS before the participant exists
    enable_stack_dumps()


# The stop signals this process received (`_note_signal`).
_signals = []
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
#: Sent to a node, it writes every thread's Python stack to its log (how a hang is diagnosed).
DUMP_SIGNAL = signal.SIGUSR1


def enable_stack_dumps() -> None:
    """Write every thread's Python stack to stderr (the node's log) on DUMP_SIGNAL."""
    faulthandler.register(DUMP_SIGNAL, all_threads=True)


def _note_signal(number, _frame) -> None:
    _signals.append(number)


def stop_if_asked() -> None:
    """Raise ExternalShutdownException once a stop signal has come (a spin loop calls it)."""
    if _signals:
        raise ExternalShutdownException()


def bound_the_end() -> None:
    """
    End this process END_TIMEOUT s from now, writing every thread's stack to its log first.

    A node that hangs while stopping (in rclpy or DDS) then never outlives its launcher's
    patience, and its log says where it hung. Not under SCHED_IDLE, where a busy machine may
    leave it no CPU time for longer.
    """
    if os.sched_getscheduler(0) != getattr(os, 'SCHED_IDLE', None):
        faulthandler.dump_traceback_later(END_TIMEOUT, exit=True)


def _bound_the_end_on_stop_signal() -> None:
    """Call `bound_the_end` from a thread of its own as soon as a stop signal is caught."""
    # Python's C-level handler writes each signal it catches to the wakeup fd at once, on any
    # thread: a main thread stuck in C code still has its end bounded.
    read_fd, write_fd = os.pipe()
    os.set_blocking(write_fd, False)
    signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)

    def watch():
        os.read(read_fd, 1)
        bound_the_end()

    threading.Thread(target=watch, name='end-watchdog', daemon=True).start()


def run_at_realtime_priority(priority: int, logger) -> None:
    """
    Put every thread of this process under SCHED_FIFO at `priority`, all on one CPU.

    Every thread, not only the caller: Fast DDS receives on threads of its own, started with
    the participant, which wake the executor; with the main thread alone under SCHED_FIFO the
    loop still lost its core to the recorder. One CPU, the last this process may use, the same
    for plant and controller: on two cores, the two of them under SCHED_FIFO on both cores once
    spun inside `publish` waiting for readers they kept from running (the machine livelocked,
    latency 100 ms); confined to one CPU they can never take every core. Refused (no
    CAP_SYS_NICE, RLIMIT_RTPRIO 0): said, and the process runs on at normal scheduling.
    """
    cpu = max(os.sched_getaffinity(0))
    try:
        threads = _schedule_threads(os.SCHED_FIFO, priority, cpu)
    except (OSError, AttributeError) as error:
        logger.warning(f'SCHED_FIFO priority {priority} refused ({error}): running at normal '
                       'priority, other work on this machine can delay the loop')
        return
    logger.info(f'running SCHED_FIFO at priority {priority} on CPU {cpu} ({threads} threads)')


def run_in_background(logger) -> None:
    """
    Put every thread of this process under SCHED_IDLE: it runs on CPU time nothing else wants.

    Its wake-ups then no longer preempt the loop's processes on a busy core: for a node off the
    loop's critical path that may lose what it has no time for (the viz: newest-only, best
    effort). Any process may lower its own scheduling; refused all the same (a kernel without
    SCHED_IDLE), it says so and runs on at normal scheduling.
    """
    try:
        threads = _schedule_threads(os.SCHED_IDLE, 0)
    except (OSError, AttributeError) as error:
        logger.warning(f'SCHED_IDLE refused ({error}): running at normal scheduling')
        return
    logger.info(f'running SCHED_IDLE ({threads} threads): only on otherwise idle CPU time')


def normal_scheduling(pid: int) -> bool:
    """
    Put every thread of process `pid` back under SCHED_OTHER; return False if refused.

    For a background node asked to stop on a busy machine: under SCHED_IDLE it may get no CPU
    time to run its shutdown. Leaving SCHED_IDLE needs CAP_SYS_NICE or an RLIMIT_NICE of 20
    (sched(7)); without either the node stays where it is.
    """
    try:
        for tid in os.listdir(f'/proc/{pid}/task'):
            os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError):
        return False
    return True


def _schedule_threads(policy: int, priority: int, cpu: int = None) -> int:
    """Put every thread of this process under `policy` (on `cpu`), all or none; return how many."""
    threads = [int(tid) for tid in os.listdir('/proc/self/task')]
    try:
        for tid in threads:
            os.sched_setscheduler(tid, policy, os.sched_param(priority))
            if cpu is not None:
                os.sched_setaffinity(tid, {cpu})
    except (OSError, AttributeError):
        for tid in threads:                  # all or nothing: no thread left half-way
            try:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
            except OSError:
                pass
        raise
    return len(threads)


def scheduling() -> str:
    """Return this thread's scheduling, e.g. 'SCHED_FIFO 10 on CPU 1' or 'SCHED_OTHER 0'."""
    policy = os.sched_getscheduler(0)
    names = {getattr(os, n): n for n in ('SCHED_OTHER', 'SCHED_FIFO', 'SCHED_RR', 'SCHED_BATCH',
                                         'SCHED_IDLE') if hasattr(os, n)}
    text = f'{names.get(policy, policy)} {os.sched_getparam(0).sched_priority}'
    cpus = os.sched_getaffinity(0)
    return text + (f' on CPU {min(cpus)}' if len(cpus) == 1 else '')


def run(*node_types, args=None) -> int:
    """
    Start the nodes of `node_types` in this process, spin them until done, and clean up.

    One executor runs them all; the last node drives the spin (its `spin`) and its `done`
    ends the run (the plant, when several run composed). If a node asks for a real-time
    priority (`realtime_priority`), the process runs under SCHED_FIFO at the highest asked; if
    every node is `background` (the viz), under SCHED_IDLE.
    SIGINT and SIGTERM are noted only (not rclpy's handlers, which shut the context down at
    any instant, a node then logging to a /rosout it can no longer publish on): the spin loop
    ends at its next turn (`stop_if_asked`), each node is destroyed, its `close()` logs its
    final report, the context is shut down last, and the exit code is 0. The launcher's end
    is such a SIGTERM (`end_with_launcher`). A node that meets
    one of the package's errors (parameters refused at start-up, a bag it cannot write) exits
    with 2 and the reason, without a traceback.
    """
    start_node_process()
    for signum in STOP_SIGNALS:
        signal.signal(signum, _note_signal)
    _bound_the_end_on_stop_signal()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    executor = None
    try:
        executor = make_executor()
        for node_type in node_types:
            nodes.append(node_type())
            executor.add_node(nodes[-1])
        # The start-up objects (rclpy, numpy, the nodes) live as long as the process: frozen out
        # of the collector, they no longer make each full collection a pause of the loop.
        gc.collect()
        gc.freeze()
        priority = max(node.realtime_priority for node in nodes)
        if priority:
            run_at_realtime_priority(priority, nodes[-1].get_logger())
        elif all(node.background for node in nodes):
            run_in_background(nodes[-1].get_logger())
        nodes[-1].spin(executor)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except Pendulum3dError as error:
        name = node_types[len(nodes)] if len(nodes) < len(node_types) else node_types[-1]
        print(f'[{getattr(name, "NODE_NAME", name.__name__)}] error: {error}', file=sys.stderr)
        return 2
    finally:
        if not _signals:
            bound_the_end()                 # (a signal bounded it when it came)
        # The executor let go of the nodes and each destroyed before its final report (a node
        # the executor holds is destroyed only later).
        if executor is not None:
            executor.shutdown(timeout_sec=SPIN_PERIOD * 10)
        for node in reversed(nodes):
            node.destroy_node()
            node.close()
        rclpy.try_shutdown()


class SetNode:
    """What every node of the set shares: `done`, scheduling wishes, `spin`, its final report."""

    realtime_priority = 0       # SCHED_FIFO priority the node asks for its process (0: none)
    background = False          # True: its process runs under SCHED_IDLE (run_in_background)

    def init_done(self) -> None:
        self.done = Future()

    def spin(self, executor) -> None:
        """Run callbacks until done; a node with a loop of its own (real time) overrides it."""
        spin_until_done(executor, self.done)

    def final_report(self):
        """Return what the node counted (rejections, ...): its final report's record."""
        return {}

    def close(self) -> None:
        """Log the final report once (`final report: {JSON}`, read by `pendulum3d run`)."""
        if not getattr(self, '_final_report_logged', False):
            self._final_report_logged = True
            self.get_logger().info('final report: ' + jsonfile.compact(self.final_report()))
