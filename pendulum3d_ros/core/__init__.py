"""
The paper's mathematics, ROS-free (never imports rclpy).

attitude (eq. 2, 5, 10), plant (eq. 4, 8), error_dynamics (eq. 9-18), controllers (GPTSMC eq.
24-33, GSMC, GFNTSMC), reference (constant, eq. 44), perturbation (the plant's departures from
the paper's setting), control_step (one control step as the nodes and the simulator take it),
simulation (the offline closed loop), batch (N trajectories at once), summary (the streaming
run summary), config (scenarios from ROS params files), param_field (a parameter declared
beside its dataclass field) and node_param_table (every node parameter). What the node set
needs besides, ROS-free, is the floor above (`pendulum3d_ros.plumbing`).
"""
