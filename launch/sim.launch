<!-- The SSMA simulator alone: world, TRACER X, sensors, /clock. -->
<launch>
  <arg name="seed" default="1"/>
  <arg name="camera" default="true"/>
  <arg name="stop_after" default="0.0"/>
  <arg name="real_time_factor" default="0.0"/>
  <arg name="lockstep" default="0.0"/>
  <!-- s of wall time the sim in lockstep waits for its driver's ready message; "": config/sim.yaml's -->
  <arg name="lockstep_start_timeout" default=""/>
  <!-- s of wall time a tick waits for a silent driver; "": config/sim.yaml's -->
  <arg name="lockstep_timeout" default=""/>
  <arg name="launch_prefix" default=""/>
  <arg name="ground_truth_dir" default=""/>
  <arg name="stats_file" default=""/>
  <!-- a rosbag the sim writes every message it publishes to (empty: none) -->
  <arg name="bag" default=""/>
  <arg name="spawn" default="origin"/>
  <arg name="publish_ground_truth_tf" default="true"/>
  <arg name="world_config" default="$(dirname)/../config/world.yaml"/>
  <arg name="required" default="true"/>

  <param name="use_sim_time" value="true"/>

  <node pkg="ssma_sim" type="sim_node" name="sim" output="screen" required="$(arg required)"
        launch-prefix="$(arg launch_prefix)">
    <rosparam command="load" file="$(dirname)/../config/sim.yaml"/>
    <rosparam command="load" file="$(arg world_config)" ns="world"/>
    <rosparam command="load" file="$(dirname)/../config/terrain.yaml"/>
    <rosparam command="load" file="$(dirname)/../config/vehicle.yaml" ns="vehicle"/>
    <rosparam command="load" file="$(dirname)/../config/sensors.yaml" ns="sensors"/>
    <param name="world/seed" value="$(arg seed)"/>
    <param name="sensors/camera/enabled" value="$(arg camera)"/>
    <param name="stop_after" value="$(arg stop_after)"/>
    <param name="real_time_factor" value="$(arg real_time_factor)"/>
    <param name="lockstep" value="$(arg lockstep)"/>
    <param if="$(eval lockstep_start_timeout != '')" name="lockstep_start_timeout" type="double"
           value="$(arg lockstep_start_timeout)"/>
    <param if="$(eval lockstep_timeout != '')" name="lockstep_timeout" type="double" value="$(arg lockstep_timeout)"/>
    <param name="ground_truth_dir" value="$(arg ground_truth_dir)"/>
    <param name="stats_file" value="$(arg stats_file)"/>
    <param name="bag" value="$(arg bag)"/>
    <param name="spawn" value="$(arg spawn)"/>
    <param name="publish_ground_truth_tf" value="$(arg publish_ground_truth_tf)"/>
  </node>
</launch>
