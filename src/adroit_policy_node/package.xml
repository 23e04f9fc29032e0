<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>adroit_policy_node</name>
  <version>0.1.0</version>
  <description>The 20 Hz ADROIT controller: time-varying linear-Gaussian, neural-network and nearest-neighbor policies, and the glove teleoperation mapping.</description>
  <maintainer email="maintainers@adroit-ros.org">ADROIT ROS maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>adroit_msgs_py</exec_depend>
  <exec_depend>adroit_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- neural-network policies; teleop reads J_tendon from the sim's model -->
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>adroit_sim_node</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
