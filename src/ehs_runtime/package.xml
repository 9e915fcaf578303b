<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ehs_runtime</name>
  <version>0.1.0</version>
  <description>The ROS-free loop of ehs_adrc: plant simulator, control stack, offline runners, scenario files, offline batch and the real-time loop core.</description>
  <maintainer email="maintainers@ehs-adrc.org">ehs_adrc maintainers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>ehs_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
