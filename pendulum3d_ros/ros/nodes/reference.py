"""
The `reference` node: streams the attitude command with its commanded rate and acceleration.

On each state stamped t_k it makes sure the commands for t_k and t_k + dt are out, so the
controller already holds the command when the state for t_k + dt reaches it (the reference is
off the critical path of the lockstep loop; only the first step waits for it). It sends them
`command_batch` steps at a time, one trajectory whose points are a step apart: when the state
of the batch's last step comes, the next batch goes. It reads the state's stamp (a state it
cannot read, not finite, not a rotation or stamped far after its sim time is refused and
counted); a duplicate state sends nothing, a state outside the last batch (stale, or a new
run) starts a batch at its own stamp. The shape (constant or eq. 44) and its values are
parameters; a change is validated and applies from the next batch (at most `command_batch`
steps later).
"""

from collections import Counter

from pendulum3d_ros.core import config
from pendulum3d_ros.core.exceptions import ParameterError
from pendulum3d_ros.core.reference import next_batch
from pendulum3d_ros.core.simulation import dt_nanoseconds
from pendulum3d_ros.core.topics import WORLD_FRAME
from pendulum3d_ros.ros import convert, params, topics
from pendulum3d_ros.ros.final_report import FinalReportFile
from pendulum3d_ros.ros.node_main import run, SetNode
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node

SPECS = params.specs('reference')


class Reference(FinalReportFile, params.ExplainedRefusals, Node, SetNode):
    """Publishes `command` and `command_mrp` ahead of the plant's clock."""

    NODE_NAME = 'reference'

    def __init__(self):
        super().__init__(self.NODE_NAME)
        self.init_done()
        params.declare(self, SPECS)
        values = params.values(self, SPECS)
        self.reference = config.reference_from_values(values)
        self.dt_ns = dt_nanoseconds(config.time_step(values))
        self.plot_period = values['plot_period']
        self.batch = values['command_batch']
        convert.command_template(self.batch)       # built now, not at the first state
        self.add_on_set_parameters_callback(self.on_set_parameters)
        self.command_pub = topics.create_publisher(self, 'command')
        self.mrp_pub = topics.create_publisher(self, 'command_mrp')
        topics.create_subscription(self, 'state', self.on_state, raw=True)
        self.sent = None                         # (first, last) stamp of the last batch
        self.rejected = Counter()

    def on_set_parameters(self, changed) -> SetParametersResult:
        names = {s.name for s in SPECS}
        updates = {p.name: p.value for p in changed if p.name in names}
        if not updates:
            return SetParametersResult(successful=True)
        values = {**params.values(self, SPECS), **updates}
        try:
            self.reference = config.reference_from_values(values)
        except ParameterError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def on_state(self, data: bytes) -> None:
        try:
            ns = convert.state_from_bytes(data)[0]
            params.check_lead(self, ns, 'state')
        except ValueError as error:
            self.rejected[convert.reason(error)] += 1
            self.get_logger().warning(f'ignoring state: {error}', throttle_duration_sec=1.0)
            return
        start = next_batch(self.sent, ns, self.dt_ns)
        if start is None:
            return                               # its commands are out
        stamps = [start + j * self.dt_ns for j in range(self.batch)]
        commands = [self.reference.at(stamp * 1e-9) for stamp in stamps]
        self.command_pub.publish(convert.command_bytes(start, commands, self.dt_ns))
        for stamp, command in zip(stamps, commands):
            if params.plot_step(stamp, self.dt_ns, self.plot_period):
                self.mrp_pub.publish(convert.vector_bytes(stamp, command.p, WORLD_FRAME))
        self.sent = (start, stamps[-1])

    def final_report(self) -> dict:
        """Return the final report: the states refused, by reason."""
        return {'rejected': dict(self.rejected)}


def main(args=None) -> int:
    return run(Reference, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
