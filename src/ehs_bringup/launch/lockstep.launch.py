"""Plant (sim or hardware bridge) + controller from one scenario file.

    ros2 launch ehs_bringup lockstep.launch.py params_file:=/path/to/scenario.yaml [plant:=sim|hw]

``plant:=sim`` (default) starts ehs_plant_sim/plant_node; ``plant:=hw`` starts
ehs_hw_bridge/bridge_node instead (the bench over CAN, or the in-process bench
emulator when the scenario's ehs_bridge section enables it). Both publish the same
topics, so the controller does not change. The scenario decides lockstep or real
time (run.mode), the model, the controller and every gain; nothing is hard-coded here.

In real time (``run.mode: realtime``) each process can be placed as a bench PC runs them
(docs/realtime.md, "The separate-process real-time graph"): ``plant_prefix:='chrt -f 80 taskset -c 0'
controller_prefix:='chrt -f 80 taskset -c 1'``, with ``ehs_plant.lockstep.cpu_dma_latency_us: 0`` in
the scenario.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler, SetEnvironmentVariable
from launch.conditions import LaunchConfigurationEquals
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    default = os.path.join(get_package_share_directory("ehs_core"), "config", "scenarios", "ch5_slow_pid.yaml")
    params = LaunchConfiguration("params_file")
    plant_prefix, controller_prefix = LaunchConfiguration("plant_prefix"), LaunchConfiguration("controller_prefix")
    sim = Node(package="ehs_plant_sim", executable="plant_node", name="ehs_plant", prefix=plant_prefix,
               parameters=[params], output="screen", condition=LaunchConfigurationEquals("plant", "sim"))
    hw = Node(package="ehs_hw_bridge", executable="bridge_node", name="ehs_bridge", prefix=plant_prefix,
              parameters=[params], output="screen", condition=LaunchConfigurationEquals("plant", "hw"))
    controller = Node(package="ehs_controllers", executable="controller_node", name="ehs_controller",
                      prefix=controller_prefix, parameters=[params], output="screen")
    stop_all = [EmitEvent(event=Shutdown())]
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default, description="scenario parameters file"),
        DeclareLaunchArgument("plant", default_value="sim", choices=["sim", "hw"],
                              description="sim: plant_node; hw: bridge_node (CAN bench or emulator)"),
        DeclareLaunchArgument("plant_prefix", default_value="",
                              description="command prefix of the plant/bridge process, e.g. 'chrt -f 80 taskset -c 0'"),
        DeclareLaunchArgument("controller_prefix", default_value="",
                              description="command prefix of the controller process, e.g. 'chrt -f 80 taskset -c 1'"),
        # publish in the caller's thread (docs/realtime.md): faster lockstep, no async writer thread
        SetEnvironmentVariable("RMW_FASTRTPS_PUBLICATION_MODE", "SYNCHRONOUS"),
        sim,
        hw,
        controller,
        # the run is over when the plant (or the bridge) ends it: stop the rest of the graph too
        RegisterEventHandler(OnProcessExit(target_action=sim, on_exit=stop_all)),
        RegisterEventHandler(OnProcessExit(target_action=hw, on_exit=stop_all)),
    ])
