"""
Launch the node set on a Jazzy install: `ros2 launch pendulum3d_ros pendulum3d.launch.py`.

Arguments: scenario (upright | tracking, the params file in share/pendulum3d_ros/config),
controller (gptsmc | gsmc | gfntsmc), record (a bag folder; empty: no recorder), viz (true:
the viz node, markers and transform for a 3D view).
Every node reads the same params file, as `pendulum3d run` does on the pip path.
"""

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    share = get_package_share_directory('pendulum3d_ros')
    scenario = LaunchConfiguration('scenario')
    controller = LaunchConfiguration('controller')
    record = LaunchConfiguration('record')
    params = PathJoinSubstitution([share, 'config', [scenario, '.yaml']])
    recording = PythonExpression(["'", record, "' != ''"])
    recorders = ParameterValue(PythonExpression(['1 if ', recording, ' else 0']),
                               value_type=int)

    def node(name, *extra, **kwargs):
        return Node(package='pendulum3d_ros', executable=name, name=name, output='screen',
                    parameters=[params, *extra], **kwargs)

    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='upright',
                              description='upright | tracking'),
        DeclareLaunchArgument('controller', default_value='gptsmc',
                              description='gptsmc | gsmc | gfntsmc'),
        DeclareLaunchArgument('record', default_value='',
                              description='bag folder to record to (empty: no recording)'),
        DeclareLaunchArgument('viz', default_value='true',
                              description='start the viz node (true | false)'),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST'),
        node('controller', {'controller': controller}),
        node('reference'),
        node('viz', condition=IfCondition(LaunchConfiguration('viz'))),
        node('recorder', {'output': record}, condition=IfCondition(recording)),
        node('plant', {'wait_for_recorders': recorders}),
    ])
