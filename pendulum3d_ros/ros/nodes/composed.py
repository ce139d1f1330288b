"""
The `composed` executable: controller, reference and plant as three nodes in one process.

The same nodes, parameters and topics as the three executables, spun by one executor (the
plant's loop drives it; its end ends the process). Messages between them stay inside one DDS
participant, with no process switch per message; the recorder and the run monitor still see
every topic. `pendulum3d run --composed` starts it instead of the three processes (the
README's Speed section has what it buys on two cores).
"""

from pendulum3d_ros.ros.node_process.run import run
from pendulum3d_ros.ros.nodes.controller import Controller
from pendulum3d_ros.ros.nodes.plant import Plant
from pendulum3d_ros.ros.nodes.reference import Reference


def main(args=None) -> int:
    return run(Controller, Reference, Plant, args=args)


if __name__ == '__main__':
    raise SystemExit(main())
