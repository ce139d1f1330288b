"""
The `controller` node: runs the active law on each state and publishes torque and diagnostics.

For every state stamped t_k it takes the command stamped t_k (the reference publishes ahead),
computes the torque, and publishes it stamped t_k with x1, x2, s and their norms. The law and
every gain are parameters: a change is checked in the on-set callback (a refusal names the
parameter, the value and the bound) and takes effect at the next control step, where the new
law is re-anchored so that its s starts at zero; only a change of the active law or of its own
gains re-anchors (`ControlStep.request`): another law's gains are kept for a later switch, and a
set to the value in use is a no-op. The active law's name is latched on
`active_controller`. A state or command that is not finite, not a rotation, in another frame,
undecodable or stamped more than 1 s after the node's sim time is refused and counted; so is
an answer whose output is not finite (no torque is published for it). The counts go into the
final report at the end (`ros/final_report.py`), with each law and the stamp of the step it
answered first (`laws`, which the run summary gives). Its health goes on /diagnostics every
second (`ros.diagnostics`): the active law, the step it was anchored at, ||s||, refusals.

The run summary of `pendulum3d run` is kept here, by the node that has x1, s and u of every
step (`core.summary.AnswerSummary`): sent latched on the hidden `_run_summary` every
plot_period steps (the supervisor's progress) and written in the final report (its figures),
so no other process needs to read a per-step topic to summarize the run.
"""

from collections import Counter

from pendulum3d_ros.core import config, node_param_table
from pendulum3d_ros.core import jsonfile
from pendulum3d_ros.core.control_step import ControlStep
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.simulation import dt_nanoseconds
from pendulum3d_ros.core.summary import AnswerSummary, RunSummary
from pendulum3d_ros.core.vec3 import norm
from pendulum3d_ros.plumbing.topic_table import SUMMARY_TOPIC
from pendulum3d_ros.ros import diagnostics, msg_convert, param_declaration, qos, topics
from pendulum3d_ros.ros.final_report import ControllerReport, FinalReportFile, Process
from pendulum3d_ros.ros.node_process.run import run
from pendulum3d_ros.ros.set_node import SetNode
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from std_msgs.msg import String

LAW_SPECS = node_param_table.law_params()
SPECS = param_declaration.specs('controller')


class Controller(FinalReportFile, param_declaration.ExplainedRefusals, Node, SetNode):
    """Answers each state with a torque (see module docstring)."""

    NODE_NAME = 'controller'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.init_done()
        param_declaration.declare(self, SPECS)
        values = param_declaration.values(self, SPECS)
        self.model = config.plant_from_values(values)
        self.dt_ns = dt_nanoseconds(config.time_step(values))
        self.plot_period = values['plot_period']
        msg_convert.command_template(values['command_batch'])     # built now, not in the loop
        self.realtime_priority = values['realtime_priority']
        self.step = ControlStep(config.controller_from_values(values), self.model)
        self.answered = AnswerSummary(RunSummary(self.step.config.gptsmc.T_c,
                                                 values['settle_tol']))
        self.last_answer = None     # (state bytes, torque bytes), for a re-sent state
        self.last_state = None
        self.rejected = Counter()     # refused states and commands by reason
        self.max_torque = 0.0         # the largest |u| published [N m]
        self.lost_commands = 0
        self.laws = []                # [stamp ns, law] of the first step each law answered
        self.anchored_ns = None       # the stamp of the step the running law was anchored at
        self.s_norm = 0.0             # ||s|| of the newest answer
        self.add_on_set_parameters_callback(self.on_set_parameters)

        self.torque_pub = topics.create_publisher(self, 'torque')
        self.diagnostic_pubs = {name: topics.create_publisher(self, name)
                                for name in ('x1', 'x2', 's', 'error_norm')}
        self.active_pub = topics.create_publisher(self, 'active_controller')
        self.summary_pub = self.create_publisher(String, SUMMARY_TOPIC, qos.LATCHED)
        self.active_kind = self.step.config.kind.value
        self.active_pub.publish(String(data=self.active_kind))
        topics.create_subscription(self, 'state', self.on_state,
                                   qos.newest(values['state_queue_depth']), raw=True)
        topics.create_subscription(self, 'command', self.on_command, raw=True)
        diagnostics.Health(self, self.health)
        self.get_logger().info(f'running {self.step.config.kind.value}')

    def on_set_parameters(self, changed) -> SetParametersResult:
        names = {s.name for s in LAW_SPECS}
        changes = {p.name: p.value for p in changed if p.name in names}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            self.step.request(self.step.target().with_values(changes))
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_state(self, msg) -> None:
        try:
            ns, p, w = msg_convert.state_from_bytes(msg)
            param_declaration.check_lead(self, ns, 'state')
        except ValueError as error:
            self.reject(error)
            return
        if self.last_answer is not None and msg == self.last_answer[0]:
            self.torque_pub.publish(self.last_answer[1])     # the plant re-sent its state
            return
        self.last_state = msg
        self.publish(self.step.add_state(ns, p, w))

    def on_command(self, msg) -> None:
        try:
            commands = msg_convert.command_from_bytes(msg)
            param_declaration.check_lead(self, commands[-1][0], 'command')
        except ValueError as error:
            self.reject(error)
            return
        self.publish([answer for ns, command in commands
                      for answer in self.step.add_command(ns, command)])

    def reject(self, error) -> None:
        self.rejected[msg_convert.reason(error)] += 1
        self.get_logger().warning(
            f'ignoring message ({sum(self.rejected.values())} so far): {error}',
            throttle_duration_sec=1.0)

    def final_report(self) -> ControllerReport:
        """Return the final report: refusals, dropped, lost, peak torque, laws, summary."""
        step = self.step
        return ControllerReport(
            rejected={**self.rejected, 'not finite output': step.nonfinite},
            lost_commands=step.lost_commands, dropped_states=step.dropped_states,
            dropped_commands=step.dropped_commands, waiting_states=len(step.states),
            max_torque=self.max_torque, laws=self.laws, summary=self.answered.report(),
            process=Process.now())

    def health(self) -> tuple:
        """Return the law's health for /diagnostics: the law, when anchored, ||s||, refusals."""
        step = self.step
        refused = sum(self.rejected.values()) + step.nonfinite
        figures = {'active_law': self.active_kind,
                   'anchored_at_s': 'not yet' if self.anchored_ns is None
                   else self.anchored_ns * 1e-9,
                   'sliding_norm': self.s_norm, 'answers': self.answered.summary.steps,
                   'refused': refused, 'lost_commands': step.lost_commands}
        if refused or step.lost_commands:
            return 'WARN', f'{self.active_kind}: messages refused or commands lost', figures
        return 'OK', f'{self.active_kind} running', figures

    def publish(self, answers) -> None:
        """Publish each answer's torque and diagnostics; say what changed."""
        for answer in answers:
            if answer.switched_to is not None:
                self.switched(answer)
            elif not self.laws:
                self.laws.append([answer.ns, self.active_kind])
                self.anchored_ns = answer.ns
            ns, out = answer.ns, answer.output
            self.max_torque = max(self.max_torque, norm(out.u))
            torque = msg_convert.torque_bytes(ns, out.u)
            self.torque_pub.publish(torque)
            self.last_answer = (self.last_state, torque)
            pubs = self.diagnostic_pubs
            pubs['x1'].publish(msg_convert.vector_bytes(ns, out.x1))
            pubs['s'].publish(msg_convert.vector_bytes(ns, out.s))
            self.answered.add(ns, out.x1, out.s, out.u)
            self.s_norm = norm(out.s)
            if param_declaration.plot_step(ns, self.dt_ns, self.plot_period):
                self.summary_pub.publish(String(data=jsonfile.compact(self.answered.report())))
                pubs['x2'].publish(msg_convert.vector_bytes(ns, out.x2))
                pubs['error_norm'].publish(msg_convert.vector_bytes(
                    ns, (norm(out.x1), norm(out.x2), norm(out.s))))
        if self.step.lost_commands > self.lost_commands:
            self.lost_commands = self.step.lost_commands
            self.get_logger().warning(
                f'no command for a state ({self.lost_commands} so far): used the next one',
                throttle_duration_sec=1.0)

    def switched(self, answer) -> None:
        """Say that a new law was anchored at this step; latch its name."""
        kind = answer.switched_to.kind.value
        self.anchored_ns = answer.ns
        if kind != self.active_kind or not self.laws:
            self.laws.append([answer.ns, kind])
        if kind != self.active_kind:
            self.active_kind = kind
            self.active_pub.publish(String(data=kind))
        self.get_logger().info(f'{kind} anchored at t = {answer.ns * 1e-9:.3f} s')


def main(args=None) -> int:
    return run(Controller, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
