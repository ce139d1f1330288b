"""
Launch the node set on a Jazzy install: `ros2 launch pendulum3d_ros pendulum3d.launch.py`.

The set `pendulum3d run` brings up, from the same description (`pendulum3d_ros.ros.node_set`,
whose LAUNCH_ARGUMENTS `--show-args` lists): every node reads the scenario's params file, then
a file of node-specific sections written at launch time (overrides.yaml in the launch's log
folder), so that `controller:=gsmc` reaches the controller over the scenario file's own
`controller:` section and the recorder is told the run (custom_data, which `pendulum3d bag
metrics` reads). The set ends when the plant has finished, or as soon as any node exits.
DDS stays on loopback unless the environment chose a range: every node sees to it itself
(`environment.ros_environment`).

Nothing here is a substitution but the LaunchConfigurations, read as text in an
OpaqueFunction: launch 3.4.x and launch_ros 0.26.x, every Jazzy release, load it alike.
"""

from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.logging import launch_config
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from pendulum3d_ros.ros import node_set


def _end_of(description, executable):
    """Return the handler that ends the whole set when `executable` exits, saying why."""
    def on_exit(event, context):
        if context.is_shutdown:
            return None                  # the set is being ended: this exit is part of it
        # launch logs a shutdown's reason only at debug level.
        reason = description.ending(executable, event.returncode)
        return [LogInfo(msg=reason), EmitEvent(event=Shutdown(reason=reason))]
    return on_exit


def _nodes(context):
    """Return the set's nodes, each given the scenario file and then the run's overrides."""
    description = node_set.from_launch_arguments(
        {name: LaunchConfiguration(name).perform(context)
         for name, _, _ in node_set.LAUNCH_ARGUMENTS})
    params = description.params_files(description.write_overrides(launch_config.log_dir))
    actions = []
    for executable in description.executables():
        node = Node(package=node_set.PACKAGE, executable=executable, output='screen',
                    parameters=params, sigterm_timeout=str(node_set.STOP_TIMEOUT))
        actions += [node, RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=_end_of(description, executable)))]
    return actions


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=text)
         for name, default, text in node_set.LAUNCH_ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
