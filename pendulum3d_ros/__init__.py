"""Simulated 3D pendulum under predefined-time global sliding mode control, over ROS 2."""

#: The ROS 2 distribution the package is for (package.xml's keys, the pinned ros-jazzy wheels):
#: ROS_DISTRO where the environment does not set it (the pip path has no setup.bash).
ROS_DISTRO = 'jazzy'
