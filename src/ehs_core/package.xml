<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_core</name>
  <version>0.1.0</version>
  <description>The ROS-free kernel of ehs_adrc: plug-in interfaces and registries, plant models, signals, parameter sets, integrators, trajectories, disturbances, sensors, metrics and the configuration schema.</description>
  <maintainer email="maintainers@ehs-adrc.org">ehs_adrc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
