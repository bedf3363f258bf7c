<!-- Monocular visual odometry (vo_node) with config/vo.yaml: camera/image_raw, camera_info and
     vehicle/state in; vo/odom, vo/points, TF odom -> base_link and /diagnostics out. Include it
     beside sim.launch with publish_ground_truth_tf:=false, so that odom -> base_link has one
     publisher. -->
<launch>
  <!-- identity: odom starts at base_link; ground_truth: at the simulator's pose of the first frame -->
  <arg name="initial_pose" default="identity"/>
  <arg name="publish_tf" default="true"/>
  <!-- TUM trajectory of base_link in odom (empty: none) -->
  <arg name="trajectory_file" default=""/>
  <arg name="config" default="$(dirname)/../config/vo.yaml"/>
  <arg name="required" default="false"/>
  <arg name="launch_prefix" default=""/>

  <node pkg="ssma_vo" type="vo_node" name="vo" output="screen" required="$(arg required)"
        launch-prefix="$(arg launch_prefix)">
    <rosparam command="load" file="$(arg config)"/>
    <param name="initial_pose" value="$(arg initial_pose)"/>
    <param name="publish_tf" value="$(arg publish_tf)"/>
    <param name="trajectory_file" value="$(arg trajectory_file)"/>
  </node>
</launch>
