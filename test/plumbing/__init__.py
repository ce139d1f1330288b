"""Tests of pendulum3d_ros.plumbing: the node set's ROS-free parts, offline."""
