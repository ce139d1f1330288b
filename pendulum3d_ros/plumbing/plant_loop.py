"""
The plant's loop: when to step, with which torque, and what to say; ROS-free.

Lockstep (default): publish the state at t_k, wait for the torque stamped t_k, hold it over [t_k,
t_k + dt], step. A torque that does not come within `torque_timeout` seconds (wall clock) is
counted as a timeout and replaced by zero torque, so the plant never hangs. Until the first torque
arrives the first state is re-sent every STARTUP_RESEND_PERIOD, which covers any discovery race at
start-up; the fallback applies only after STARTUP_GRACE. Back-pressure (`plumbing.back_pressure`):
the state of step k is held back while a listener (recorder, run monitor) has reported less than
step k - `listener_window`, so a loaded machine slows the run down instead of losing recorded
messages. A held loop forgets listeners gone from the graph, and says which one holds it.

Paced lockstep (`rate` > 0, the real-time factor): the state of step k is also held until its
wall-clock deadline (`plumbing.lockstep_pacer`); the trajectory is the lockstep one at any rate and
load.

Real time: step at absolute wall-clock deadlines t0 + k dt with the newest torque (a late
step does not push the following ones back). The clock starts (t0) when the first torque has
come (or, without one, after STARTUP_GRACE), so discovery is not a late step. The torque that
answers the state of step k counts as on time when it is there for step k + 1; an older one
is late; none, or one older than `torque_max_age`, is missing (zero torque). A real-time
torque stamped after the newest state (future) or not newer than the one held (stale) is
refused, as is, in either mode, one larger than `torque_limit` in norm (too large).

A `Perturbation` (core/perturbation.py) applies here as in the offline simulator: the state
sent is the measurement (noisy, the attitude through the message's quaternion), the torque
applied is the answer saturated and `delay_steps` late, the plant stepped is the true one.

The node (`ros/nodes/plant.py`) is the loop's `io` (see `LoopIO`): it publishes, answers the
graph questions and logs; it calls `torque`, `refuse`, `progress`, `tick` (its watchdog timer)
and `run_due` (its spin loop). Wall time comes from `clock` (monotonic seconds).
"""

from __future__ import annotations

from collections import Counter
import math
import time
from typing import Callable, Dict, Iterable, Optional, Tuple

from pendulum3d_ros.core.attitude import quat_to_mrp
from pendulum3d_ros.core.exceptions import BadMessage, ParameterError
from pendulum3d_ros.core.node_param_table import Mode
from pendulum3d_ros.core.perturbation import Actuator, Perturbation, sensor_for, true_plant
from pendulum3d_ros.core.plant import Integrator, PlantParams, State, step
from pendulum3d_ros.core.summary import LatencyHistogram
from pendulum3d_ros.core.vec3 import norm, Vec
from pendulum3d_ros.plumbing.back_pressure import ProgressWindow
from pendulum3d_ros.plumbing.lockstep_pacer import Pacer
from pendulum3d_ros.plumbing.messages import reason

STARTUP_RESEND_PERIOD = 0.5      # [s] wall, while no torque has arrived yet
STARTUP_GRACE = 10.0             # [s] wall, for the first torque before the fallback applies
MATCH_GRACE = 0.5                # [s] wall, readers present before the first step
GRAPH_PERIOD = 1.0               # [s] wall, between looks for listeners gone, while held
REALTIME_ON_TIME = 0.99          # below this fraction of on-time torques, the plant says so
# Latencies of torques more than this many steps after their state are not measured (their
# state's publish time is forgotten): they count in the histogram's overflow bin.
LATENCY_WINDOW = 1000
ZERO = (0.0, 0.0, 0.0)


class LoopIO:
    """What the loop asks of its node; the methods a node implements (here: do nothing)."""

    def send_state(self, k: int, ns: int, x: State, seen: Optional[State] = None) -> None:
        """Publish the state of step k, stamped `ns` (`seen`: the noisy measurement of x)."""

    def send_applied(self, k: int, ns: int, u: Vec) -> None:
        """Publish the torque applied over step k (after the next state, off the critical path)."""

    def subscribers_ready(self) -> bool:
        """Return True once controller and every awaited listener have matched."""
        return True

    def listeners_on_graph(self) -> Iterable[str]:
        """Return the names of the listeners still on the graph."""
        return ()

    def say(self, level: str, text: str) -> None:
        """Log `text` at `level` ('info' or 'warning'); the loop has throttled it already."""

    def loop_finished(self) -> None:
        """Take note that the run's duration is done (called after the final report)."""

    def scheduling(self) -> str:
        """Describe the process's scheduling, for the warning that real time falls behind."""
        return 'with normal scheduling'


class Throttle:
    """Per-message throttling on the loop's clock: one message per key and period."""

    def __init__(self):
        self.said: Dict[str, float] = {}

    def allows(self, key: str, period: float, now: float) -> bool:
        """Return True if `key` was not said within `period` seconds before `now` (note it)."""
        last = self.said.get(key)
        if last is not None and now - last < period:
            return False
        self.said[key] = now
        return True


def check_timing(mode: Mode, rate: float) -> None:
    """Refuse (ParameterError) a rate outside lockstep: real time runs at the wall clock."""
    if rate and mode is not Mode.LOCKSTEP:
        raise ParameterError(f'rate {rate:g} paces lockstep; {mode.value} runs at the wall '
                             'clock by itself (leave one of them out)')


class PlantLoop:
    """The plant's stepping in lockstep, paced lockstep or real time (see the module)."""

    def __init__(self, x: State, params: PlantParams, integrator: Integrator, dt_ns: int,
                 steps: int, mode: Mode, io: LoopIO, *, listener_window: int = 500,
                 rate: float = 0.0, torque_limit: float = 1e5, torque_max_age_ns: int = 50_000_000,
                 clock: Callable[[], float] = time.monotonic,
                 perturbation: Perturbation = Perturbation()):
        if dt_ns <= 0:
            raise ParameterError(f'dt must be > 0, not {dt_ns} ns')
        check_timing(mode, rate)
        self.x, self.params, self.integrator = x, params, integrator
        self.actual = true_plant(params, perturbation)      # the plant the torque acts on
        self.sensor = sensor_for(perturbation)
        self.actuator = Actuator(perturbation, ZERO)
        self.seen: Optional[Tuple[int, State]] = None      # (k, the measurement of step k)
        self.dt_ns, self.steps, self.mode, self.io, self.clock = dt_ns, steps, mode, io, clock
        self.k = 0
        self.torque_limit = torque_limit
        self.torque_max_age_ns = torque_max_age_ns
        lockstep = mode is Mode.LOCKSTEP
        self.window = ProgressWindow(listener_window * dt_ns if lockstep else 0)
        self.pacer = Pacer(rate, dt_ns) if rate else None
        self.stats = {'steps': 0, 'timeouts': 0, 'stale': 0, 'bad': 0, 'on_time': 0, 'late': 0,
                      'missing': 0, 'held': 0, 'held_s': 0.0}
        self.rejected = Counter()          # refused torques by reason
        self.latency = LatencyHistogram(bin_s=1e-5, limit_s=1.0)
        self.published_at: Dict[int, float] = {}    # stamp -> wall time, for latency
        self.max_torque = 0.0              # the largest |u| applied [N m]
        self.last_state_ns = -1            # the stamp of the newest state published
        self.newest_torque: Optional[Tuple[int, Vec]] = None     # (ns, u), real time
        self.torque_seen = False
        self.started = False
        self.started_at: Optional[float] = None
        self.looked: Optional[Tuple[float, int]] = None     # (wall time, steps) at health()
        self.finished = False
        self.ready_since: Optional[float] = None   # wall time the readers were all there
        self.waiting_since: Optional[float] = None  # wall time the current state went out
        self.held_since: Optional[float] = None    # wall time the next state was held back
        self.paced_until: Optional[float] = None   # paced lockstep: the next state is due
        self.deadline: Optional[float] = None      # real time: wall time of the next step
        self.graph_checked = -math.inf             # wall time the listeners were looked for
        self.throttle = Throttle()

    # --- what comes in ------------------------------------------------------------------------

    def stamp(self) -> int:
        """Return t_k in ns, the stamp of the current state."""
        return self.k * self.dt_ns

    def refuse(self, error: ValueError) -> None:
        """Count a torque refused (`error.reason`: malformed, stale, ...) and say so."""
        why = reason(error)
        self.rejected[why] += 1
        self.stats['stale' if why == 'stale' else 'bad'] += 1
        self._say('warning', f'ignoring torque: {error}', 'refused', 1.0)

    def torque(self, ns: int, u: Vec) -> None:
        """Take the torque stamped `ns`: step (lockstep), hold it (real time), or refuse it."""
        try:
            self._check(ns, u)
        except BadMessage as error:
            self.refuse(error)
            return
        sent = self.published_at.pop(ns, None)
        if sent is not None:
            self.latency.add(self.clock() - sent)
        self.torque_seen = True
        if self.mode is Mode.REALTIME:
            self.newest_torque = (ns, u)
            if self.deadline is None and self.started and not self.finished:
                self.start_clock()
        elif self.waiting_since is not None and ns == self.stamp():
            self.advance(u)
        else:                              # not the state waiting: an old or repeated answer
            self.stats['stale'] += 1
            self.rejected['stale'] += 1

    def _check(self, ns: int, u: Vec) -> None:
        if not norm(u) <= self.torque_limit:
            raise BadMessage('too large', f'torque |u| = {norm(u):g} N m exceeds '
                             f'torque_limit = {self.torque_limit:g} N m')
        if self.mode is Mode.REALTIME and ns > self.stamp():
            raise BadMessage('future', f'torque stamped {ns} ns, after the state at '
                             f'{self.stamp()} ns')
        if (self.mode is Mode.REALTIME and self.newest_torque is not None
                and ns <= self.newest_torque[0]):
            raise BadMessage('stale', f'torque stamped {ns} ns, not newer than the one held')

    def progress(self, name: str, newest_ns: int) -> None:
        """Note a listener's progress; publish the state held back if it is now allowed."""
        self.window.report(name, newest_ns)
        if self.held_since is not None and self.window.allows(self.stamp()):
            self.release()

    # --- stepping -----------------------------------------------------------------------------

    def publish_state(self) -> None:
        """Send the state at t_k and note when (latency, the lockstep timeout)."""
        ns = self.stamp()
        if self.sensor is None:
            self.io.send_state(self.k, ns, self.x)
        else:
            if self.seen is None or self.seen[0] != self.k:     # a re-sent state: the same
                q, w = self.sensor.measure(self.k, *self.x, scalar=True)
                self.seen = (self.k, (quat_to_mrp(q), w))
            self.io.send_state(self.k, ns, self.x, seen=self.seen[1])
        self.last_state_ns = ns
        now = self.clock()
        self.published_at[ns] = now
        self.waiting_since = now

    def advance(self, u: Vec) -> None:
        """Step over [t_k, t_k + dt] with u (saturated, delayed); finish or publish t_k+1."""
        ns, k = self.stamp(), self.k
        u = self.actuator.apply(u)
        self.max_torque = max(self.max_torque, norm(u))
        forgotten = ns - LATENCY_WINDOW * self.dt_ns
        if self.published_at.pop(forgotten, None) is not None:
            self.latency.add(math.inf)     # its torque never came within the window
        self.x = step(ns * 1e-9, self.x, u, self.dt_ns * 1e-9, self.actual, self.integrator)
        self.k += 1
        self.stats['steps'] += 1
        self.waiting_since = None
        if self.steps and self.k >= self.steps:
            self.finish()
        elif self.window.allows(self.stamp()):
            self.publish_when_due()
        else:
            self.held_since = self.clock()
            self.stats['held'] += 1
        self.io.send_applied(k, ns, u)

    def publish_when_due(self) -> None:
        """Publish the next state now, or (paced lockstep) note when it is due."""
        if self.pacer is None:
            self.publish_state()
            return
        now = self.clock()
        due = self.pacer.due(self.k, now)
        if due > now:
            self.paced_until = due          # run_due publishes it then
        else:
            self.publish_state()

    def release(self) -> None:
        """Publish the state that was held back for a listener."""
        self.stats['held_s'] += self.clock() - self.held_since
        self.held_since = None
        self.publish_when_due()

    def finish(self) -> None:
        """End the run: no more deadlines; the final report; tell the node."""
        self.waiting_since = self.deadline = self.paced_until = None
        self.finished = True
        self.report(final=True)
        self.io.loop_finished()

    # --- the watchdog (the node's timer) ------------------------------------------------------

    def tick(self, torque_timeout: float) -> None:
        """Start once subscribers are there; re-send the first state; time out; watch listeners."""
        now = self.clock()
        if self.held_since is not None:
            self.wait_for_listeners(now)
            return
        if not self.started:
            self._start_when_matched(now)
            return
        if self.waiting_since is None or self.deadline is not None:     # real time: running
            return
        waited = now - self.waiting_since
        grace = max(torque_timeout, STARTUP_GRACE)
        if not self.torque_seen and now - self.started_at < grace:
            # The controller may not have matched yet: re-send, and give discovery
            # STARTUP_GRACE before the fallback applies.
            if waited > STARTUP_RESEND_PERIOD:
                self.publish_state()
            return
        if self.mode is Mode.REALTIME:
            self.io.say('warning', f'no torque within {grace:g} s: starting the real-time '
                        'clock without one (missing torques count)')
            self.start_clock()
        elif waited > torque_timeout:
            self.stats['timeouts'] += 1
            self._say('warning', f'no torque for t = {self.stamp() * 1e-9:.3f} s within '
                      f'{waited:.2f} s: applying zero torque (fallback)', 'timeout', 1.0)
            self.advance(ZERO)

    def _start_when_matched(self, now: float) -> None:
        # The graph lists a reader a moment before every writer of it has matched it (seen
        # with a composed set): start once the readers have been there MATCH_GRACE.
        if not self.io.subscribers_ready():
            self.ready_since = None
        elif self.ready_since is None:
            self.ready_since = now
        elif now - self.ready_since > MATCH_GRACE:
            self.started = True
            self.started_at = now
            self.io.say('info', 'subscribers matched: starting')
            self.publish_state()

    def wait_for_listeners(self, now: float) -> None:
        """While the next state is held back: forget listeners gone from the graph; say so."""
        if now - self.graph_checked > GRAPH_PERIOD:
            self.graph_checked = now
            for name in self.window.keep_only(self.io.listeners_on_graph()):
                self.io.say('warning', f'listener {name} left: no longer waiting for it')
        if self.window.allows(self.stamp()):
            self.release()
        elif now - self.held_since > 1.0:
            name, ns = self.window.slowest()
            self._say('info', f'waiting for {name}: it holds the loop up to t = {ns * 1e-9:.3f}'
                      f' s, the loop is at t = {self.stamp() * 1e-9:.3f} s (held '
                      f'{now - self.held_since:.1f} s)', 'held', 5.0)

    # --- deadlines: real time, paced lockstep (the node's spin loop) --------------------------

    def run_due(self) -> Optional[float]:
        """
        Do what is due by now; return the seconds to the next deadline (None: none is set).

        Paced lockstep: publish the state whose deadline has come. Real time: take every step
        whose deadline has passed, each with the newest torque, without waiting in between
        (absolute deadlines: a late step does not move the next one).
        """
        while not self.finished:
            now = self.clock()
            if self.paced_until is not None:
                if self.paced_until > now:
                    return self.paced_until - now
                self.paced_until = None
                self.publish_state()
                continue
            if self.deadline is None:
                return None
            if self.deadline > now:
                return self.deadline - now
            self.deadline += self.dt_ns * 1e-9
            self.realtime_step()
        return None

    def start_clock(self) -> None:
        """Real time: the step of the state published last is due one dt from now."""
        self.deadline = self.clock() + self.dt_ns * 1e-9

    def realtime_step(self) -> None:
        """Apply the newest torque to the state at t_k, step, publish t_k+1."""
        newest = self.newest_torque
        if newest is None or self.stamp() - newest[0] > self.torque_max_age_ns:
            self.stats['missing'] += 1
            u = ZERO
        else:
            ns, u = newest
            self.stats['on_time' if ns == self.stamp() else 'late'] += 1
        self.advance(u)

    # --- reports ------------------------------------------------------------------------------

    def realtime_report(self) -> dict:
        """Return the real-time figures: steps, on_time, late, missing, latency, wall rate."""
        s = self.stats
        wall = max(self.clock() - self.started_at, 1e-9)
        p50, p99 = (self.latency.percentile(f) for f in (0.5, 0.99))
        return {'steps': s['steps'], 'on_time': s['on_time'], 'late': s['late'],
                'missing': s['missing'],
                'latency_p50_ms': None if p50 is None else p50 * 1e3,
                'latency_p99_ms': None if p99 is None else p99 * 1e3,
                'steps_per_s_wall': s['steps'] / wall}

    def health(self) -> tuple:
        """
        Return (level, message, figures) of the loop's health, for /diagnostics.

        The rate achieved is the steps per wall second since the previous look. WARN when
        torques were missing or timed out, or in real time fewer than REALTIME_ON_TIME of them
        came on time; ERROR when the state is not finite.
        """
        s = self.stats
        now = self.clock()
        then, steps = self.looked or (self.started_at or now, 0)
        self.looked = (now, s['steps'])
        figures = {'mode': self.mode.value, 't_s': self.stamp() * 1e-9, 'steps': s['steps'],
                   'rate_steps_per_s': (s['steps'] - steps) / max(now - then, 1e-9),
                   'on_time_fraction': s['on_time'] / s['steps'] if s['steps'] else 1.0,
                   'late_torques': s['late'], 'missing_torques': s['missing'],
                   'timeouts': s['timeouts'], 'refused_torques': s['bad'] + s['stale']}
        if self.mode is not Mode.REALTIME:
            figures['on_time_fraction'] = 1.0           # every step waits for its torque
        if not all(math.isfinite(v) for part in self.x for v in part):
            return 'ERROR', 'the state is not finite', figures
        if not self.started:
            return 'OK', 'waiting for subscribers', figures
        if s['missing'] or s['timeouts']:
            return 'WARN', 'torques missing: zero torque applied', figures
        if (self.mode is Mode.REALTIME and s['steps'] > 100
                and figures['on_time_fraction'] < REALTIME_ON_TIME):
            return 'WARN', 'not keeping real time', figures
        return 'OK', f'{s["steps"]} steps', figures

    def counts(self) -> dict:
        """Return the final report's figures: every count, the real-time ones in real time."""
        figures = {'t': self.stamp() * 1e-9, **self.stats, 'rejected': dict(self.rejected),
                   'state_finite': all(math.isfinite(v) for part in self.x for v in part),
                   'max_torque': self.max_torque, 'last_state_ns': self.last_state_ns}
        if self.started and self.mode is Mode.REALTIME:
            figures.update(self.realtime_report())
        if self.pacer is not None:
            figures['paced'] = self.pacer.report()
        return figures

    def report(self, final: bool = False) -> None:
        """Say the counts so far (`final`: the last time), and whether real time keeps up."""
        if not self.started:
            if not final:
                self._say('info', 'waiting for subscribers (controller, recorder, ...)',
                          'waiting', 5.0)
            return
        s = self.stats
        latency = ''
        p50, p99 = (self.latency.percentile(f) for f in (0.5, 0.99))
        if p50 is not None:
            latency = (f', state->torque latency median {p50 * 1e3:.3f} ms, '
                       f'p99 {p99 * 1e3:.3f} ms')
        if self.mode is Mode.REALTIME:
            counts = (f'{self.realtime_report()["steps_per_s_wall"]:.0f} steps/s wall (target '
                      f'{1e9 / self.dt_ns:.0f}), on time {s["on_time"]}, late {s["late"]}, '
                      f'missing {s["missing"]}')
        else:
            counts = f'timeouts {s["timeouts"]}, stale {s["stale"]}'
            if self.pacer is not None:
                counts += (f', paced at {self.pacer.rate:g} x wall time (fell behind '
                           f'{self.pacer.fell_behind} times, {self.pacer.lost_s:.2f} s)')
        self.io.say('info', f'{"final: " if final else ""}t = {self.stamp() * 1e-9:.3f} s, '
                    f'{s["steps"]} steps, {counts}, bad {s["bad"]}{latency}')
        if (self.mode is Mode.REALTIME and s['steps'] > 100
                and s['on_time'] < REALTIME_ON_TIME * s['steps']):
            self._say('warning', f'only {s["on_time"] / s["steps"]:.1%} of the steps had their '
                      'torque on time: this machine is not keeping the loop in real time (load '
                      'from other work, or too few cores for the node set; the plant runs '
                      f'{self.io.scheduling()})', 'behind', 10.0)

    def _say(self, level: str, text: str, key: str, period: float) -> None:
        if self.throttle.allows(key, period, self.clock()):
            self.io.say(level, text)
