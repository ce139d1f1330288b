"""Simulated 3D pendulum under predefined-time global sliding mode control, over ROS 2."""
