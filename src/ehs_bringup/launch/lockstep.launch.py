"""Plant (sim) + controller from one scenario file.

    ros2 launch ehs_bringup lockstep.launch.py params_file:=/path/to/scenario.yaml

The scenario decides lockstep or real time (run.mode), the model, the controller
and every gain; nothing is hard-coded here.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default = os.path.join(get_package_share_directory("ehs_core"), "config", "scenarios", "ch5_slow_pid.yaml")
    params = LaunchConfiguration("params_file")
    plant = Node(package="ehs_plant_sim", executable="plant_node", name="ehs_plant",
                 parameters=[params], output="screen")
    controller = Node(package="ehs_controllers", executable="controller_node", name="ehs_controller",
                      parameters=[params], output="screen")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default, description="scenario parameters file"),
        plant,
        controller,
        # the run is over when the plant ends it: stop the rest of the graph too
        RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=[EmitEvent(event=Shutdown())])),
    ])
