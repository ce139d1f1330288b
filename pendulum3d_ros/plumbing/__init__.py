"""
The node set's ROS-free plumbing, on the paper's model (core): never imports rclpy.

cdr (classic CDR, stamps as integer ns), topic_table (the set's topics: name, type, QoS,
publisher), messages (messages read as the core's tuples), back_pressure (lockstep held to its
slowest listener), lockstep_pacer (paced lockstep's deadlines), plant_loop (the plant node's
loop), run_spec (one run over DDS, every option once), scene (what a 3D view draws), jsonfile
(the one JSON writer). The nodes (ros), the bag floor and the analysis build on it.
"""
