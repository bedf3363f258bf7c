<!-- The vehicle drives itself: sim + planner_node (+ the online mobility model and map_node
     when costs is costmap). Goals on /move_base_simple/goal (rviz's 2D Nav Goal) or the
     move_base action. costs: costmap (mobility-aware: ssl_node's online combined model into
     map_node), ground_truth (the oracle: the simulator's classes), none (mobility-unaware). -->
<launch>
  <arg name="seed" default="1"/>
  <arg name="costs" default="none"/>
  <arg name="camera" default="$(eval costs == 'costmap')"/>
  <arg name="world_config" default="$(dirname)/../config/world.yaml"/>
  <arg name="real_time_factor" default="0.0"/>
  <arg name="lockstep" default="0.1"/>
  <arg name="spawn" default="origin"/>
  <arg name="bag" default=""/>
  <arg name="ground_truth_dir" default=""/>
  <arg name="stats_file" default=""/>
  <arg name="stop_after" default="0.0"/>
  <arg name="planner_config" default="$(dirname)/../config/planner.yaml"/>
  <arg name="learning_dir" default=""/>
  <arg name="required" default="true"/>

  <include file="$(dirname)/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="camera" value="$(arg camera)"/>
    <arg name="world_config" value="$(arg world_config)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="lockstep" value="$(arg lockstep)"/>
    <arg name="spawn" value="$(arg spawn)"/>
    <arg name="bag" value="$(arg bag)"/>
    <arg name="ground_truth_dir" value="$(arg ground_truth_dir)"/>
    <arg name="stats_file" value="$(arg stats_file)"/>
    <arg name="stop_after" value="$(arg stop_after)"/>
    <arg name="required" value="$(arg required)"/>
  </include>

  <node pkg="ssma_planner" type="planner_node" name="planner" output="screen" required="$(arg required)">
    <rosparam command="load" file="$(arg planner_config)"/>
    <rosparam command="load" file="$(dirname)/../config/vehicle.yaml" ns="vehicle"/>
    <rosparam command="load" file="$(dirname)/../config/terrain.yaml"/>
    <rosparam command="load" file="$(dirname)/../config/driver.yaml" ns="recovery"/>
    <param name="costs" value="$(arg costs)"/>
  </node>
</launch>
