<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ucm_bringup</name>
  <version>0.1.0</version>
  <description>CLI, multi-process launcher, MCAP recorder, replay and analysis.</description>
  <maintainer email="ucm@localhost">ucm developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ucm_dynamics</exec_depend>
  <exec_depend>ucm_msgs_py</exec_depend>
  <exec_depend>ucm_plants</exec_depend>
  <exec_depend>ucm_controllers</exec_depend>
  <exec_depend>ucm_nodes</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- mcap, mcap-ros2-support: pip (requirements.txt), no rosdep key -->
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
