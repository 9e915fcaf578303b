<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_plant_sim</name>
  <version>0.1.0</version>
  <description>Simulated plant node: valve-controlled EHSS or pump-controlled EHA, lockstep or real time.</description>
  <maintainer email="maintainers@ehs-adrc.org">ehs_adrc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ehs_core</exec_depend>
  <exec_depend>ehs_msgs</exec_depend>
  <exec_depend>ehs_ros</exec_depend>
  <exec_depend>ehs_runtime</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
