"""
The `reference` node: streams the attitude command with its commanded rate and acceleration.

A command depends on time alone, so the reference reads no state: it follows the plant's
`/clock` (every clock_period steps, the plant's value) and keeps the commands out
clock_period + 2 command_batch steps ahead of it, so the controller already holds the command
of every state that comes before the next /clock, with two batches to spare (the reference is
off the critical path of the loop). It sends them `command_batch` steps at a time, one
trajectory whose points are a step apart. The first /clock goes with the first state, which
the plant re-sends until the first torque: only the first step waits for the reference. A
/clock outside what was sent (fallen behind, or a new run) starts the batches at its own
stamp. The shape (constant or eq. 44) and its values are parameters; a change is validated
and applies from the next batch sent (at most clock_period + 3 command_batch steps later).
"""

from pendulum3d_ros.core import config
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.reference import batches_due
from pendulum3d_ros.core.simulation import dt_nanoseconds
from pendulum3d_ros.plumbing.topic_table import WORLD_FRAME
from pendulum3d_ros.ros import msg_convert, param_declaration, topics
from pendulum3d_ros.ros.final_report import FinalReportFile, Process, ReferenceReport
from pendulum3d_ros.ros.node_process.run import run
from pendulum3d_ros.ros.set_node import SetNode
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

SPECS = param_declaration.specs('reference')


class Reference(FinalReportFile, param_declaration.ExplainedRefusals, Node, SetNode):
    """Publishes `command` and `command_mrp` ahead of the plant's clock."""

    NODE_NAME = 'reference'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.init_done()
        param_declaration.declare(self, SPECS)
        values = param_declaration.values(self, SPECS)
        self.reference = config.reference_from_values(values)
        self.dt_ns = dt_nanoseconds(config.time_step(values))
        self.plot_period = values['plot_period']
        self.batch = values['command_batch']
        self.lead_ns = (values['clock_period'] + 2 * self.batch) * self.dt_ns
        msg_convert.command_template(self.batch)       # built now, not in the loop
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.command_pub = topics.create_publisher(self, 'command')
        self.mrp_pub = topics.create_publisher(self, 'command_mrp')
        self.sent = None                         # (first, last) stamp of the last batch
        self.batches = 0                         # sent so far
        topics.create_subscription(self, '/clock', self.on_clock)

    def on_set_parameters(self, changed) -> SetParametersResult:
        names = {s.name for s in SPECS}
        updates = {p.name: p.value for p in changed if p.name in names}
        if not updates:
            return SetParametersResult(successful=True)
        values = {**param_declaration.values(self, SPECS), **updates}
        try:
            self.reference = config.reference_from_values(values)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_clock(self, msg) -> None:
        self.send_due(msg_convert.stamp_to_ns(msg.clock))

    def send_due(self, ns: int) -> None:
        """Send the batches due at sim time `ns` (core.reference.batches_due)."""
        for start in batches_due(self.sent, ns, self.lead_ns, self.dt_ns, self.batch):
            stamps = [start + j * self.dt_ns for j in range(self.batch)]
            commands = [self.reference.at(stamp * 1e-9) for stamp in stamps]
            self.command_pub.publish(msg_convert.command_bytes(start, commands, self.dt_ns))
            for stamp, command in zip(stamps, commands):
                if param_declaration.plot_step(stamp, self.dt_ns, self.plot_period):
                    self.mrp_pub.publish(msg_convert.vector_bytes(stamp, command.p, WORLD_FRAME))
            self.sent = (start, stamps[-1])
            self.batches += 1

    def final_report(self) -> ReferenceReport:
        """Return the final report: the batches sent."""
        return ReferenceReport(self.batches, Process.now())


def main(args=None) -> int:
    return run(Reference, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
