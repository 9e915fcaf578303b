<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_tools</name>
  <version>0.1.0</version>
  <description>The command-line tools of ehs_adrc (./ehs demo, experiment, compare, reproduce, batch, convergence, feasibility, bench, docs).</description>
  <maintainer email="maintainers@ehs-adrc.org">ehs_adrc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>ehs_bringup</exec_depend>
  <exec_depend>ehs_controllers</exec_depend>
  <exec_depend>ehs_core</exec_depend>
  <exec_depend>ehs_hw_bridge</exec_depend>
  <exec_depend>ehs_msgs</exec_depend>
  <exec_depend>ehs_plant_sim</exec_depend>
  <exec_depend>ehs_record</exec_depend>
  <exec_depend>ehs_ros</exec_depend>
  <exec_depend>ehs_runtime</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- pip: rosbags (not in rosdep; scripts/requirements-bench.txt) -->
  <!-- pip: optuna (optional, ./ehs tune only; scripts/requirements-studies.txt) -->
  <!-- pip: ray (optional, the sweep and tune option ray only; scripts/requirements-studies.txt) -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
