<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pendulum3d_ros</name>
  <version>0.1.0</version>
  <description>
    Simulated 3D pendulum in closed loop over ROS 2 under the predefined-time global sliding
    mode controller (GPTSMC), with the GSMC and GFNTSMC comparison laws, MCAP recording and
    the paper's figures.
  </description>
  <maintainer email="maintainers@pendulum3d-ros.org">pendulum3d_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <url type="website">https://github.com/pendulum3d-ros/pendulum3d_ros</url>
  <url type="repository">https://github.com/pendulum3d-ros/pendulum3d_ros</url>
  <url type="bugtracker">https://github.com/pendulum3d-ros/pendulum3d_ros/issues</url>

  <author email="maintainers@pendulum3d-ros.org">pendulum3d_ros maintainers</author>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosidl_parser</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- Run-time Python packages rosdep has no key for (not in rosdistro rosdep/python.yaml):
       mcap, mcap-ros2-support, zstandard, foxglove-sdk and imageio-ffmpeg, installed with pip at the versions of
       requirements.txt (the line is in README.md; test/lint/test_dependencies.py PIP_ONLY). -->

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <!-- scipy: the studies draw attitudes with scipy.spatial.transform.Rotation. -->
  <exec_depend>python3-scipy</exec_depend>

  <export>
    <build_type>ament_python</build_type>
    <rosdoc2>rosdoc2.yaml</rosdoc2>
  </export>
</package>
