"""Tests of pendulum3d_ros.ros that start no node: wire formats, launch arguments, outcomes."""
