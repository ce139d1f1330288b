"""
Offline closed-loop simulation of a scenario: plant, reference and law in one process.

The loop is the one the nodes run over DDS in lockstep: at t_k = k dt the controller sees the
state and the command at t_k, its torque is held over [t_k, t_k + dt] and the plant steps.
Times are integer nanoseconds (t_k = k * dt_ns), as ROS stamps are, so both agree exactly.
The scenario's `perturbation` (core/perturbation.py) may make the plant differ from the law's
model, the sensing noisy and the torque saturated or late; the summary then takes the true
attitude error and the applied torque, the series `u_applied` the torque held over each step.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import time
from typing import Callable, Dict, List, Optional

from pendulum3d_ros.core.attitude import mrp_error, quat_to_mrp, via_quaternion
from pendulum3d_ros.core.config import Scenario
from pendulum3d_ros.core.control_step import ControlStep
from pendulum3d_ros.core.controllers import ControllerConfig
from pendulum3d_ros.core.error_dynamics import DEFAULT_LIFT_LIMIT
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.perturbation import Actuator, sensor_for, true_plant
from pendulum3d_ros.core.plant import step
from pendulum3d_ros.core.run_report import Description, RunReport
from pendulum3d_ros.core.summary import law_list, RunSummary, SETTLE_TOL, unjoined_steps
from pendulum3d_ros.core.vec3 import Vec


def dt_nanoseconds(dt: float) -> int:
    """Return the step in whole nanoseconds (ROS time resolution)."""
    return int(round(dt * 1e9))


def step_count(duration: float, dt: float) -> int:
    """Return the number of control steps in `duration`."""
    return int(round(duration / dt))


@dataclass
class TimeSeries:
    """Samples at t_k, one per control step: state, command, x1, x2, s, torque, disturbance."""

    t: List[float] = field(default_factory=list)
    p: List[Vec] = field(default_factory=list)
    w: List[Vec] = field(default_factory=list)
    p_command: List[Vec] = field(default_factory=list)
    x1: List[Vec] = field(default_factory=list)
    x2: List[Vec] = field(default_factory=list)
    s: List[Vec] = field(default_factory=list)
    u: List[Vec] = field(default_factory=list)
    d: List[Vec] = field(default_factory=list)
    u_applied: List[Vec] = field(default_factory=list)


@dataclass
class RunResult:
    """A finished run: its time series, its report and the final state."""

    series: TimeSeries
    report: RunReport
    final_state: tuple
    crossings: int = 0      # passages of the attitude error through 180 degrees
    reanchors: int = 0      # re-anchors of the law by the lift (error_dynamics.lift_mrp)

    @property
    def summary(self) -> dict:
        """Return the report as the JSON object `simulate --json` writes."""
        return self.report.json()


def describe(scenario: Scenario) -> Description:
    """Return the description of a run of `scenario` (see `RunSummary.summary`)."""
    return Description(scenario.name, scenario.controller.kind.value, scenario.integrator.value,
                       scenario.dt, scenario.duration)


def simulate(scenario: Scenario, settle_tol: float = SETTLE_TOL,
             progress: Optional[Callable[[float], None]] = None,
             switches: Optional[Dict[int, ControllerConfig]] = None,
             lift_limit: Optional[float] = DEFAULT_LIFT_LIMIT) -> RunResult:
    """
    Run the scenario's closed loop for its duration and return the series and summary.

    `switches` maps a step index k to a controller configuration that takes over at t_k,
    re-anchored there, as the controller node does when a parameter changes. `lift_limit`
    is the 180 degree handling of `error_dynamics.lift_mrp` (None: eq. (10) as printed).
    """
    if not scenario.duration > 0.0:
        raise ParameterError('duration must be > 0 for the offline simulator (duration 0 runs '
                             'the nodes until stopped: `pendulum3d run --duration 0`)')
    plant, dt, reference = scenario.plant, scenario.dt, scenario.reference
    control = ControlStep(scenario.controller, plant, lift_limit=lift_limit)
    dt_ns = dt_nanoseconds(dt)
    steps = step_count(scenario.duration, dt)
    x = scenario.initial_state
    perturbation = scenario.perturbation
    actual = true_plant(plant, perturbation)
    sensor = sensor_for(perturbation)
    actuator = Actuator(perturbation, (0.0, 0.0, 0.0))
    series = TimeSeries()
    summary = RunSummary(scenario.controller.gptsmc.T_c, settle_tol)
    start = time.perf_counter()
    for k in range(steps):
        ns = k * dt_ns
        t = ns * 1e-9
        command = reference.at(t)
        # The controller sees attitudes as the state and command messages carry them: as
        # unit quaternions. Near x1 = 0 the law is not Lipschitz (dg/dx1 ~ |x1|^-p1), so even
        # that last-bit difference would grow; with it, DDS and offline runs agree bit for bit.
        seen = replace(command, p=via_quaternion(command.p))
        if switches and k in switches:
            control.request(switches[k])
        if sensor is None:
            p_seen, w_seen = via_quaternion(x[0]), x[1]
        else:
            q, w_seen = sensor.measure(k, x[0], x[1], scalar=True)
            p_seen = via_quaternion(quat_to_mrp(q))     # measured, then sent as the plant does
        out = control.answer(ns, p_seen, w_seen, seen).output
        u = actuator.apply(out.u)
        for name, value in (('t', t), ('p', x[0]), ('w', x[1]), ('p_command', command.p),
                            ('x1', out.x1), ('x2', out.x2), ('s', out.s), ('u', out.u),
                            ('d', actual.disturbance.at(t)), ('u_applied', u)):
            getattr(series, name).append(value)
        # With noise the law's x1 is of the attitude it saw: the summary takes the true one.
        summary.add(t, out.x1 if sensor is None else mrp_error(x[0], command.p), out.s, u)
        x = step(t, x, u, dt_ns * 1e-9, actual, scenario.integrator)
        if progress is not None and k % 1000 == 0:
            progress(t)
    wall = time.perf_counter() - start
    anchors = [(0, scenario.controller.kind.value)] + [
        (k * dt_ns, config.kind.value) for k, config in sorted((switches or {}).items())
        if k < steps]
    described = summary.summary(describe(scenario), wall, law_list(anchors),
                                unjoined_steps(steps, {}))
    return RunResult(series=series, report=described, final_state=x,
                     crossings=control.crossings, reanchors=control.reanchors)
