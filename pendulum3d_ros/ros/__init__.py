"""
The ROS floor: conversions, QoS, parameters, the node process, the launcher, and the nodes.

Everything here is wiring around `pendulum3d_ros.core` and `pendulum3d_ros.plumbing` (and
`pendulum3d_ros.bag` for the recorder and the player): the nodes convert messages, call the
core and publish. `node_process` is what a node's process does around its nodes (run,
executor, signals, stack dumps, scheduling, memory); `set_node` the base of every node,
`polled_readers` the readers some nodes empty in batches.
"""
