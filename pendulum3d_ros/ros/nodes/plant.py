"""
The `plant` node: integrates the 3D pendulum and publishes its state and the sim clock.

Lockstep (default): publish /clock and the state at t_k, wait for the torque stamped t_k, hold
it over [t_k, t_k + dt], step. A torque that does not come within `torque_timeout` seconds
(wall clock) is reported and replaced by zero torque, so the plant never hangs. Until the first
torque arrives the first state is re-sent, which covers any discovery race at start-up.
Back-pressure (`core.flow`): the state of step k is held back while a listener (recorder,
run monitor) on the graph has reported less than step k - `listener_window` on `_progress`,
so a loaded machine slows the run down instead of losing recorded messages.

Paced lockstep (`rate` > 0, the real-time factor): lockstep whose state of step k is also held
until its wall-clock deadline (`core.pacing`: absolute deadlines t0 + k dt / rate from the
first answered step, the schedule restarted rather than caught up when more than
`pacing.CATCH_UP` behind). The spin loop waits for the deadline as it does in real time; a
state goes out once the listeners allow it and its deadline has passed. The trajectory is the
lockstep one at any rate and load: only the wall time it takes changes.

Real time: step at absolute wall-clock deadlines t0 + k dt (callbacks run in between, so a
late step does not push the following ones back) with the newest torque. The clock starts
(t0) when the first torque has come, as the lockstep loop does (the first state is re-sent
until then), so the first exchange's discovery and warm-up are not a late step. The torque
that answers the state of step k counts as on time when it is there for step k + 1; an older
one is late; none, or one older than `torque_max_age`, is missing (zero torque). Those counts
and the state-to-torque latency (a histogram: percentiles in constant memory) are reported
every `report_period` and, at the end, as one JSON line (`final report: {...}`) that
`pendulum3d run` reads, with the scheduling the process got (`realtime_priority` > 0 asks for
SCHED_FIFO: node_main).
"""

from collections import Counter
from dataclasses import replace
import enum
import math
import time

from pendulum3d_ros.core import config
from pendulum3d_ros.core.controllers import parse_enum
from pendulum3d_ros.core.exceptions import BadMessage, ParameterError
from pendulum3d_ros.core.flow import ProgressWindow
from pendulum3d_ros.core.pacing import Pacer
from pendulum3d_ros.core.plant import step
from pendulum3d_ros.core.simulation import dt_nanoseconds, step_count
from pendulum3d_ros.core.summary import LatencyHistogram
from pendulum3d_ros.core.topics import PROGRESS_TOPIC, WORLD_FRAME
from pendulum3d_ros.core.vec3 import norm
from pendulum3d_ros.ros import convert, params, qos, topics
from pendulum3d_ros.ros.node_main import DoneMixin, run, scheduling
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Header

STARTUP_RESEND_PERIOD = 0.5      # [s] wall, while no torque has arrived yet
STARTUP_GRACE = 10.0             # [s] wall, for the first torque before the fallback applies
MATCH_GRACE = 0.5                # [s] wall, readers present before the first step
REALTIME_ON_TIME = 0.99          # below this fraction of on-time torques, the plant says so


class Mode(enum.Enum):
    """Timing mode of the plant."""

    LOCKSTEP = 'lockstep'
    REALTIME = 'realtime'


# The writers keep qos.HISTORY messages: the loop stays two thirds of that ahead at most.
SPECS = [replace(s, high=qos.HISTORY * 2 // 3) if s.name == 'listener_window' else s
         for s in params.specs('plant')]

# Latencies of torques more than this many steps after their state are not measured (their
# state's publish time is forgotten): they count in the histogram's overflow bin.
LATENCY_WINDOW = 1000


class Plant(params.ExplainedRefusals, Node, DoneMixin):
    """Publishes clock and state; applies torques (see module docstring)."""

    NODE_NAME = 'plant'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.init_done()
        params.declare(self, SPECS)
        values = params.values(self, SPECS)
        self.params = config.plant_from_values(values)
        self.integrator = config.integrator_from_values(values)
        self.mode = parse_enum(Mode, 'mode', values['mode'])
        self.dt_ns = dt_nanoseconds(config.time_step(values))
        self.steps = step_count(values['duration'], self.dt_ns * 1e-9) if values['duration'] else 0
        self.x = config.initial_state_from_values(values)
        self.k = 0
        self.clock_period = values['clock_period']
        self.plot_period = values['plot_period']
        self.waiting_since = None          # wall time the current state was published
        self.torque_seen = False
        self.newest_torque = None          # (ns, u), real time
        self.published_at = {}             # stamp -> wall time, for latency
        self.stats = {'steps': 0, 'timeouts': 0, 'stale': 0, 'bad': 0, 'on_time': 0, 'late': 0,
                      'missing': 0, 'held': 0, 'held_s': 0.0}
        self.rejected = Counter()          # refused torques by reason
        self.last_state_ns = -1            # the stamp of the newest state published
        self.max_torque = 0.0              # the largest |u| applied [N m]
        self.torque_limit = values['torque_limit']
        self.latency = LatencyHistogram(bin_s=1e-5, limit_s=1.0)
        self.torque_max_age_ns = int(values['torque_max_age'] * 1e9)
        self.realtime_priority = values['realtime_priority']
        lockstep = self.mode is Mode.LOCKSTEP
        self.window = ProgressWindow(values['listener_window'] * self.dt_ns if lockstep else 0)
        self.held_since = None             # wall time the next state was held back
        if values['rate'] and not lockstep:
            raise ParameterError(f'rate = {values["rate"]:g} paces lockstep; real time runs '
                                 'at 1 x wall time by itself (rate must be 0 there)')
        self.pacer = Pacer(values['rate'], self.dt_ns) if values['rate'] else None
        self.paced_until = None            # paced lockstep: wall time the next state is due
        self.graph_checked = 0.0           # wall time the listeners were last looked for

        self.clock_pub = topics.create_publisher(self, '/clock')
        self.state_pub = topics.create_publisher(self, 'state')
        self.mrp_pub = topics.create_publisher(self, 'attitude_mrp')
        self.disturbance_pub = topics.create_publisher(self, 'disturbance')
        self.applied_pub = topics.create_publisher(self, 'applied_torque')
        topics.create_subscription(self, 'torque', self.on_torque, raw=True)
        self.create_subscription(Header, PROGRESS_TOPIC, self.on_progress, qos.PROGRESS)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.01, self.watchdog, clock=wall)
        self.create_timer(values['report_period'], self.report, clock=wall)
        self.started = False
        self.ready_since = None            # wall time the readers were first all there
        self.deadline = None               # real time: wall time of the next step
        self.get_logger().info(
            f'{self.mode.value} plant, dt = {self.dt_ns * 1e-9:g} s, {self.integrator.value}, '
            f'{self.steps or "unlimited"} steps; waiting for '
            f'controller, reference, {values["wait_for_recorders"]} recorder(s) and '
            f'{values["wait_for_monitors"]} monitor(s)')

    # --- shared ------------------------------------------------------------------------------

    def stamp(self) -> int:
        return self.k * self.dt_ns

    def publish_state(self) -> None:
        ns = self.stamp()
        self.state_pub.publish(convert.state_bytes(ns, *self.x))      # the critical path first
        self.last_state_ns = ns
        if self.k % self.clock_period == 0:
            self.clock_pub.publish(convert.clock_bytes(ns))
        if params.plot_step(ns, self.dt_ns, self.plot_period):
            self.mrp_pub.publish(convert.vector_bytes(ns, self.x[0], WORLD_FRAME))
            self.disturbance_pub.publish(convert.vector_bytes(
                ns, self.params.disturbance.at(ns * 1e-9)))
        now = time.monotonic()
        self.published_at[ns] = now
        self.waiting_since = now

    def advance(self, u) -> None:
        """Step over [t_k, t_k + dt] with u held; finish or publish the next state."""
        ns = self.stamp()
        self.max_torque = max(self.max_torque, norm(u))
        forgotten = ns - LATENCY_WINDOW * self.dt_ns
        if self.published_at.pop(forgotten, None) is not None:
            self.latency.add(math.inf)     # its torque never came within the window
        self.x = step(ns * 1e-9, self.x, u, self.dt_ns * 1e-9, self.params, self.integrator)
        self.k += 1
        self.stats['steps'] += 1
        self.waiting_since = None
        if self.steps and self.k >= self.steps:
            self.finish()
        elif self.window.allows(self.stamp()):
            self.publish_when_due()
        else:
            self.held_since = time.monotonic()
            self.stats['held'] += 1
        if params.plot_step(ns, self.dt_ns, self.plot_period):      # after the critical path
            self.applied_pub.publish(convert.vector_bytes(ns, u))

    def publish_when_due(self) -> None:
        """Publish the next state now, or (paced lockstep) note when it is due."""
        if self.pacer is None:
            self.publish_state()
            return
        now = time.monotonic()
        due = self.pacer.due(self.k, now)
        if due > now:
            self.paced_until = due          # the spin loop publishes it then
        else:
            self.publish_state()

    def finish(self) -> None:
        self.waiting_since = None
        self.deadline = None
        self.paced_until = None
        self.report(final=True)
        if not self.done.done():
            self.done.set_result(True)

    def ready(self) -> bool:
        """
        Return True once the controller and every listener have matched.

        Controller and reference read the state; a recorder reads every plant topic (it
        subscribes to a topic once it has seen its publisher); a monitor reads the torque,
        as the plant itself does, and x1 and s (the run summary's series). Each listener has
        reported its progress once. When the controller runs in this process (composed)
        nothing else orders this before the first step.
        """
        recorders = self.get_parameter('wait_for_recorders').value
        monitors = self.get_parameter('wait_for_monitors').value
        return (len(self.window.listeners) >= recorders + monitors
                and self.state_pub.get_subscription_count() >= 2 + recorders
                and self.mrp_pub.get_subscription_count() >= recorders
                and self.disturbance_pub.get_subscription_count() >= recorders
                and self.applied_pub.get_subscription_count() >= recorders
                and self.count_subscribers('torque') >= 1 + recorders + monitors
                and all(self.count_subscribers(name) >= recorders + monitors
                        for name in ('x1', 's'))
                and self.count_publishers('torque') >= 1)

    def on_torque(self, msg) -> None:
        try:
            ns, u = convert.torque_from_bytes(msg)
            if not norm(u) <= self.torque_limit:
                raise BadMessage('too large', f'torque |u| = {norm(u):g} N m exceeds '
                                 f'torque_limit = {self.torque_limit:g} N m')
            if self.mode is Mode.REALTIME and ns > self.stamp():
                raise BadMessage('future', f'torque stamped {ns} ns, after the state at '
                                 f'{self.stamp()} ns')
            if self.mode is Mode.REALTIME and self.newest_torque and ns <= self.newest_torque[0]:
                raise BadMessage('stale', f'torque stamped {ns} ns, not newer than the one held')
        except ValueError as error:
            self.rejected[convert.reason(error)] += 1
            self.stats['stale' if convert.reason(error) == 'stale' else 'bad'] += 1
            self.get_logger().warning(f'ignoring torque: {error}', throttle_duration_sec=1.0)
            return
        sent = self.published_at.pop(ns, None)
        if sent is not None:
            self.latency.add(time.monotonic() - sent)
        self.torque_seen = True
        if self.mode is Mode.REALTIME:
            self.newest_torque = (ns, u)
            if self.deadline is None and not self.done.done():
                self.start_clock()
        elif self.waiting_since is not None and ns == self.stamp():
            self.advance(u)
        else:
            self.stats['stale'] += 1
            self.rejected['stale'] += 1

    def on_progress(self, msg) -> None:
        """Note a listener's progress; publish the state held back if it is now allowed."""
        self.window.report(msg.frame_id, convert.stamp_to_ns(msg.stamp))
        if self.held_since is not None and self.window.allows(self.stamp()):
            self.release()

    def release(self) -> None:
        """Publish the state that was held back for a listener."""
        self.stats['held_s'] += time.monotonic() - self.held_since
        self.held_since = None
        self.publish_when_due()

    def wait_for_listeners(self) -> None:
        """While the next state is held back: forget listeners gone from the graph; say so."""
        now = time.monotonic()
        if now - self.graph_checked > 1.0:
            self.graph_checked = now
            present = {f'{e.node_namespace.rstrip("/")}/{e.node_name}' for e in
                       self.get_publishers_info_by_topic(self.resolve_topic_name(PROGRESS_TOPIC))}
            for name in self.window.keep_only(present):
                self.get_logger().warning(f'listener {name} left: no longer waiting for it')
        if self.window.allows(self.stamp()):
            self.release()
        elif now - self.held_since > 1.0:
            name, ns = self.window.slowest()
            self.get_logger().info(
                f'waiting for {name}: it holds the loop up to t = {ns * 1e-9:.3f} s, the loop '
                f'is at t = {self.stamp() * 1e-9:.3f} s (held {now - self.held_since:.1f} s)',
                throttle_duration_sec=5.0)

    def watchdog(self) -> None:
        """Start when subscribers are there; re-send the first state until its torque; time out."""
        if self.held_since is not None:
            self.wait_for_listeners()
            return
        if not self.started:
            # The graph lists a reader a moment before every writer of it has matched it (seen
            # with a composed set): start once the readers have been there MATCH_GRACE.
            if not self.ready():
                self.ready_since = None
            elif self.ready_since is None:
                self.ready_since = time.monotonic()
            elif time.monotonic() - self.ready_since > MATCH_GRACE:
                self.started = True
                self.started_at = time.monotonic()
                self.get_logger().info('subscribers matched: starting')
                self.publish_state()
            return
        if self.waiting_since is None or self.deadline is not None:     # real time: running
            return
        waited = time.monotonic() - self.waiting_since
        timeout = self.get_parameter('torque_timeout').value
        grace = max(timeout, STARTUP_GRACE)
        if not self.torque_seen and time.monotonic() - self.started_at < grace:
            # Before the first torque the controller may not have matched yet: re-send, and
            # give discovery STARTUP_GRACE before the fallback applies.
            if waited > STARTUP_RESEND_PERIOD:
                self.publish_state()
            return
        if self.mode is Mode.REALTIME:
            self.get_logger().warning(f'no torque within {grace:g} s: starting the real-time '
                                      'clock without one (missing torques count)')
            self.start_clock()
        elif waited > timeout:
            self.stats['timeouts'] += 1
            self.get_logger().warning(
                f'no torque for t = {self.stamp() * 1e-9:.3f} s within {waited:.2f} s: '
                'applying zero torque (fallback)', throttle_duration_sec=1.0)
            self.advance((0.0, 0.0, 0.0))

    # --- deadlines: real time, paced lockstep ------------------------------------------------

    def spin(self, executor) -> None:
        """Run callbacks until done; step (real time) or publish (paced) at each deadline."""
        while not self.done.done():
            if self.paced_until is not None:
                wait = self.paced_until - time.monotonic()
                if wait > 0.0:
                    executor.spin_once(timeout_sec=wait)
                else:
                    self.paced_until = None
                    self.publish_state()
                continue
            if self.deadline is None:
                executor.spin_once(timeout_sec=0.01)
                continue
            wait = self.deadline - time.monotonic()
            if wait > 0.0:
                executor.spin_once(timeout_sec=wait)
            else:
                self.deadline += self.dt_ns * 1e-9
                self.realtime_step()

    def start_clock(self) -> None:
        """Real time: the step of the state published last is due one dt from now."""
        self.deadline = time.monotonic() + self.dt_ns * 1e-9

    def realtime_step(self) -> None:
        """Apply the newest torque to the state at t_k, step, publish t_k+1."""
        newest = self.newest_torque
        if newest is None or self.stamp() - newest[0] > self.torque_max_age_ns:
            self.stats['missing'] += 1
            u = (0.0, 0.0, 0.0)
        else:
            ns, u = newest
            self.stats['on_time' if ns == self.stamp() else 'late'] += 1
        self.advance(u)

    def realtime_report(self) -> dict:
        """Return the real-time figures: steps, on_time, late, missing, latency, wall rate."""
        s = self.stats
        wall = max(time.monotonic() - self.started_at, 1e-9)
        p50, p99 = (self.latency.percentile(f) for f in (0.5, 0.99))
        return {'steps': s['steps'], 'on_time': s['on_time'], 'late': s['late'],
                'missing': s['missing'],
                'latency_p50_ms': None if p50 is None else p50 * 1e3,
                'latency_p99_ms': None if p99 is None else p99 * 1e3,
                'steps_per_s_wall': s['steps'] / wall}

    def figures(self) -> dict:
        """Return the final report: every count, and the real-time figures in real time."""
        figures = {'t': self.stamp() * 1e-9, **self.stats, 'rejected': dict(self.rejected),
                   'state_finite': all(math.isfinite(v) for part in self.x for v in part),
                   'max_torque': self.max_torque, 'last_state_ns': self.last_state_ns,
                   'scheduling': scheduling()}
        if self.started and self.mode is Mode.REALTIME:
            figures.update(self.realtime_report())
        if self.pacer is not None:
            figures['paced'] = self.pacer.report()
        return figures

    def close(self) -> None:
        """Say what ran, also when stopped by a signal before the end (then the report)."""
        if not self.done.done():
            self.report(final=True)
        super().close()

    def report(self, final: bool = False) -> None:
        if not self.started:
            if not final:
                self.get_logger().info('waiting for subscribers (controller, recorder, ...)',
                                       throttle_duration_sec=5.0)
            return
        s = self.stats
        latency = ''
        p50, p99 = (self.latency.percentile(f) for f in (0.5, 0.99))
        if p50 is not None:
            latency = (f', state->torque latency median {p50 * 1e3:.3f} ms, '
                       f'p99 {p99 * 1e3:.3f} ms')
        if self.mode is Mode.REALTIME:
            figures = self.realtime_report()
            counts = (f'{figures["steps_per_s_wall"]:.0f} steps/s wall (target '
                      f'{1e9 / self.dt_ns:.0f}), on time {s["on_time"]}, late {s["late"]}, '
                      f'missing {s["missing"]}')
        else:
            counts = f'timeouts {s["timeouts"]}, stale {s["stale"]}'
            if self.pacer is not None:
                pacer = self.pacer
                counts += (f', paced at {pacer.rate:g} x wall time (fell behind '
                           f'{pacer.fell_behind} times, {pacer.lost_s:.2f} s)')
        self.get_logger().info(f'{"final: " if final else ""}t = {self.stamp() * 1e-9:.3f} s, '
                               f'{s["steps"]} steps, {counts}, bad {s["bad"]}{latency}')
        if (self.mode is Mode.REALTIME and s['steps'] > 100
                and s['on_time'] < REALTIME_ON_TIME * s['steps']):
            self.get_logger().warning(
                f'only {s["on_time"] / s["steps"]:.1%} of the steps had their torque on time: '
                'this machine is not keeping the loop in real time (load from other work, or '
                f'too few cores for the node set; the plant runs {scheduling()})',
                throttle_duration_sec=10.0)


def main(args=None) -> int:
    return run(Plant, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
