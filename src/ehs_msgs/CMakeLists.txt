cmake_minimum_required(VERSION 3.8)
project(ehs_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SensorState.msg"
  "msg/ActuatorCommand.msg"
  "msg/StateEstimate.msg"
  "msg/ControllerState.msg"
  "msg/PlantTruth.msg"
  "msg/ActuatorStatus.msg"
  "msg/LoopBatch.msg"
  DEPENDENCIES std_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
