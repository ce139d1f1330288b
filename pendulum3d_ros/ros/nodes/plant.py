"""
The `plant` node: integrates the 3D pendulum and publishes its state and the sim clock.

Its loop (lockstep, paced lockstep, real time; timeouts, the zero-torque fallback, refused
torques, back-pressure from the listeners) is `plumbing.plant_loop.PlantLoop`; the node wires it:
the torque and `_progress` subscriptions and the watchdog timer call the loop, and the loop
publishes through the node (`LoopIO`). Until its subscribers have matched the plant waits:
the controller, and the recorders and monitors it is told to wait for. Counts are
logged every `report_period`, sent as loop health on /diagnostics every second
(`ros.diagnostics`: steps, rate achieved, on-time fraction, late and missing torques) and, at
the end, in the node's final report (`ros/final_report.py`), which `pendulum3d run` reads,
with the scheduling the process got (`realtime_priority` > 0 asks for SCHED_FIFO: node_process).
"""

from dataclasses import replace

from pendulum3d_ros.core import config
from pendulum3d_ros.core.controllers import parse_enum
from pendulum3d_ros.core.node_param_table import Mode
from pendulum3d_ros.core.simulation import dt_nanoseconds, step_count
from pendulum3d_ros.plumbing.plant_loop import LoopIO, PlantLoop
from pendulum3d_ros.plumbing.topic_table import PROGRESS_TOPIC, SUMMARY_TOPIC, WORLD_FRAME
from pendulum3d_ros.ros import diagnostics, msg_convert, param_declaration, qos, topics
from pendulum3d_ros.ros.final_report import FinalReportFile, PlantReport, Process
from pendulum3d_ros.ros.node_process.run import run
from pendulum3d_ros.ros.node_process.scheduling import scheduling
from pendulum3d_ros.ros.node_process.signals import stop_if_asked
from pendulum3d_ros.ros.set_node import SetNode
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Header

# The writers keep qos.HISTORY messages: the loop stays two thirds of that ahead at most.
SPECS = [replace(s, high=qos.HISTORY * 2 // 3) if s.name == 'listener_window' else s
         for s in param_declaration.specs('plant')]


class Plant(FinalReportFile, param_declaration.ExplainedRefusals, Node, SetNode, LoopIO):
    """Publishes clock and state; applies torques through its `PlantLoop` (see the module)."""

    NODE_NAME = 'plant'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.init_done()
        param_declaration.declare(self, SPECS)
        values = param_declaration.values(self, SPECS)
        self.params = config.plant_from_values(values)
        self.clock_period = values['clock_period']
        self.plot_period = values['plot_period']
        self.realtime_priority = values['realtime_priority']
        dt_ns = dt_nanoseconds(config.time_step(values))
        self.loop = PlantLoop(
            config.initial_state_from_values(values), self.params,
            config.integrator_from_values(values), dt_ns,
            step_count(values['duration'], dt_ns * 1e-9) if values['duration'] else 0,
            parse_enum(Mode, 'mode', values['mode']), self,
            listener_window=values['listener_window'], rate=values['rate'],
            torque_limit=values['torque_limit'],
            torque_max_age_ns=int(values['torque_max_age'] * 1e9),
            perturbation=config.perturbation_from_values(values))

        self.clock_pub = topics.create_publisher(self, '/clock')
        self.state_pub = topics.create_publisher(self, 'state')
        self.mrp_pub = topics.create_publisher(self, 'attitude_mrp')
        self.disturbance_pub = topics.create_publisher(self, 'disturbance')
        self.applied_pub = topics.create_publisher(self, 'applied_torque')
        topics.create_subscription(self, 'torque', self.on_torque, raw=True)
        self.create_subscription(Header, PROGRESS_TOPIC,
                                 topics.quiet_at_shutdown(self, self.on_progress), qos.PROGRESS)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.01, topics.quiet_at_shutdown(self, self.watchdog), clock=wall)
        self.create_timer(values['report_period'],
                          topics.quiet_at_shutdown(self, self.loop.report), clock=wall)
        diagnostics.Health(self, self.loop.health)
        loop = self.loop
        self.get_logger().info(
            f'{loop.mode.value} plant, dt = {dt_ns * 1e-9:g} s, {loop.integrator.value}, '
            f'{loop.steps or "unlimited"} steps; waiting for '
            f'controller, reference, {values["wait_for_recorders"]} recorder(s), '
            f'{values["wait_for_monitors"]} monitor(s) and {values["wait_for_viewers"]} '
            'viz node(s)')

    # --- what the loop asks of the node (LoopIO) ---------------------------------------------

    def send_state(self, k: int, ns: int, x, seen=None) -> None:
        # The critical path first: what the sensor measures; the plots get the true attitude.
        self.state_pub.publish(msg_convert.state_bytes(ns, *(x if seen is None else seen)))
        if k % self.clock_period == 0:
            self.clock_pub.publish(msg_convert.clock_bytes(ns))
        if param_declaration.plot_step(ns, self.loop.dt_ns, self.plot_period):
            self.mrp_pub.publish(msg_convert.vector_bytes(ns, x[0], WORLD_FRAME))
            self.disturbance_pub.publish(msg_convert.vector_bytes(
                ns, self.loop.actual.disturbance.at(ns * 1e-9)))

    def send_applied(self, k: int, ns: int, u) -> None:
        if param_declaration.plot_step(ns, self.loop.dt_ns, self.plot_period):
            self.applied_pub.publish(msg_convert.vector_bytes(ns, u))

    def subscribers_ready(self) -> bool:
        """
        Return True once the controller and every listener have matched.

        The controller reads the state (the reference follows /clock, sent with the first
        state, which the loop re-sends until the first torque); a recorder reads every plant
        topic (it subscribes to a topic once it has seen its publisher) and has reported its
        progress once; a run monitor reads the controller's `_run_summary`; a viz node reads
        the attitude and the applied torque, and each recorder its `viz/*` topics (else a
        short run's bag may hold no frame of the view). When the controller runs in this
        process (composed) nothing else orders this before the first step.
        """
        recorders = self.get_parameter('wait_for_recorders').value
        monitors = self.get_parameter('wait_for_monitors').value
        viewers = self.get_parameter('wait_for_viewers').value
        return (len(self.loop.window.listeners) >= recorders
                and self.count_subscribers(SUMMARY_TOPIC) >= monitors
                and self.state_pub.get_subscription_count() >= 1 + recorders
                and self.mrp_pub.get_subscription_count() >= recorders + viewers
                and self.disturbance_pub.get_subscription_count() >= recorders
                and self.applied_pub.get_subscription_count() >= recorders + viewers
                and (not viewers or all(self.count_subscribers(name) >= recorders
                                        for name in ('viz/markers', 'viz/body')))
                and self.count_subscribers('torque') >= 1 + recorders
                and all(self.count_subscribers(name) >= recorders for name in ('x1', 's'))
                and self.count_publishers('torque') >= 1)

    def listeners_on_graph(self):
        return {f'{e.node_namespace.rstrip("/")}/{e.node_name}' for e in
                self.get_publishers_info_by_topic(self.resolve_topic_name(PROGRESS_TOPIC))}

    def say(self, level: str, text: str) -> None:
        # rclpy fixes the severity of each call site: one per level.
        if level == 'warning':
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def loop_finished(self) -> None:
        if not self.done.done():
            self.done.set_result(True)

    def scheduling(self) -> str:
        return f'under {scheduling()}'

    # --- callbacks ---------------------------------------------------------------------------

    def on_torque(self, msg) -> None:
        try:
            ns, u = msg_convert.torque_from_bytes(msg)
        except ValueError as error:
            self.loop.refuse(error)
            return
        self.loop.torque(ns, u)

    def on_progress(self, msg) -> None:
        self.loop.progress(msg.frame_id, msg_convert.stamp_to_ns(msg.stamp))

    def watchdog(self) -> None:
        self.loop.tick(self.get_parameter('torque_timeout').value)

    def spin(self, executor) -> None:
        """Run callbacks until done, waking for the loop's deadlines (real time, paced)."""
        while not self.done.done():
            stop_if_asked()
            wait = self.loop.run_due()
            if self.done.done():
                break
            executor.spin_once(timeout_sec=0.01 if wait is None else wait)

    def final_report(self) -> PlantReport:
        """Return the final report: the loop's counts and the process's scheduling."""
        return PlantReport(**self.loop.counts(), scheduling=scheduling(), process=Process.now())

    def close(self) -> None:
        """Say what ran, also when stopped by a signal before the end (then the report)."""
        if not self.done.done():
            self.loop.report(final=True)
        super().close()


def main(args=None) -> int:
    return run(Plant, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
