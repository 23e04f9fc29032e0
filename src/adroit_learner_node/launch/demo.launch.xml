<!--
  The demonstration graph for users with a system ROS 2 Jazzy (`ros2 launch adroit_learner_node demo.launch.xml`):
  the sim with the pickup scene, the teleop node (paper eq. 2) and the scripted operator, in /adroit, in real
  time, the operator starting at the first hand frame. Watch it with `ros2 topic echo /adroit/glove/joint_states`
  or record it with `ros2 bag record`; `adroit demo record` with the scripted operator records the same graph
  in lockstep, reproducibly. The tube's heading: heading_rad:=0.5 (rad, in [-pi, pi]).
-->
<launch>
  <arg name="heading_rad" default="0.0"/>
  <arg name="timing" default="realtime"/>

  <!-- This host only unless the user set a range (README, several machines); the executables then
       bind loopback only (adroit_msgs_py.dds). -->
  <set_env name="ROS_AUTOMATIC_DISCOVERY_RANGE" value="$(env ROS_AUTOMATIC_DISCOVERY_RANGE LOCALHOST)"/>

  <group>
    <push-ros-namespace namespace="adroit"/>
    <node pkg="adroit_sim_node" exec="sim" name="sim" output="screen">
      <param name="timing" value="$(var timing)"/>
      <param name="scene" value="pickup"/>
      <param name="initial_state.heading_rad" value="$(var heading_rad)"/>
    </node>
    <node pkg="adroit_policy_node" exec="teleop" name="teleop" output="screen">
      <param name="timing" value="$(var timing)"/>
    </node>
    <node pkg="adroit_learner_node" exec="operator" name="operator" output="screen">
      <param name="timing" value="$(var timing)"/>
      <param name="heading_rad" value="$(var heading_rad)"/>
      <param name="autostart" value="true"/>
    </node>
  </group>
</launch>
