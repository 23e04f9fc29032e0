<!--
  The learning graph for users with a system ROS 2 Jazzy (`ros2 launch adroit_learner_node learn.launch.xml`):
  one lockstep sim + controller worker in /adroit and the learner. `adroit learn` brings up the same graph
  without ros2 launch. The defaults learn positioning with gravity assisting finger flexion; for rotation:
  task:=rotation variant:=cw scene:=rotation gravity:=against hand_pose:=hook state_layout:=hand_object ticks:=100
  (and object:=rod, thick-cylinder or bar for another object)
-->
<launch>
  <arg name="task" default="positioning"/>
  <arg name="variant" default="assisted"/>
  <arg name="scene" default="positioning"/>
  <arg name="gravity" default="assisted"/>
  <arg name="object" default="tube"/>
  <arg name="hand_pose" default="zero"/>
  <arg name="state_layout" default="hand"/>
  <arg name="ticks" default="50"/>
  <arg name="iterations" default="15"/>
  <arg name="samples" default="5"/>
  <arg name="out" default="runs/launch"/>

  <!-- This host only unless the user set a range (README, several machines); the executables then
       bind loopback only (adroit_msgs_py.dds). -->
  <set_env name="ROS_AUTOMATIC_DISCOVERY_RANGE" value="$(env ROS_AUTOMATIC_DISCOVERY_RANGE LOCALHOST)"/>

  <group>
    <push-ros-namespace namespace="adroit"/>
    <node pkg="adroit_sim_node" exec="sim" name="sim" output="screen">
      <param name="timing" value="lockstep"/>
      <param name="scene" value="$(var scene)"/>
      <param name="gravity" value="$(var gravity)"/>
      <param name="object" value="$(var object)"/>
      <param name="initial_state.hand_pose" value="$(var hand_pose)"/>
    </node>
    <node pkg="adroit_policy_node" exec="policy" name="policy" output="screen">
      <param name="timing" value="lockstep"/>
      <param name="state_layout" value="$(var state_layout)"/>
      <param name="episode.ticks" value="$(var ticks)"/>
    </node>
    <node pkg="adroit_learner_node" exec="learner" name="learner" output="screen">
      <param name="task" value="$(var task)"/>
      <param name="variant" value="$(var variant)"/>
      <param name="object" value="$(var object)"/>
      <param name="iterations" value="$(var iterations)"/>
      <param name="samples_per_iteration" value="$(var samples)"/>
      <param name="output_dir" value="$(var out)"/>
      <param name="workers" value="['/adroit']"/>
    </node>
  </group>
</launch>
