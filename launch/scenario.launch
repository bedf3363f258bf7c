<!-- The default headless scenario (grows with later issues): collection run + rviz snapshots. -->
<launch>
  <arg name="seed" default="1"/>
  <arg name="real_time_factor" default="0.0"/>
  <arg name="duration" default="300.0"/>
  <arg name="out_dir" default="/tmp/ssma_scenario"/>
  <arg name="snapshot_times" default="[20.0, 150.0, 290.0]"/>
  <arg name="snapshots" default="true"/>
  <arg name="camera" default="true"/>

  <include file="$(dirname)/collect.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="duration" value="$(arg duration)"/>
    <arg name="out_dir" value="$(arg out_dir)"/>
    <arg name="camera" value="$(arg camera)"/>
  </include>

  <node if="$(arg snapshots)" pkg="ssma_eval" type="snapshot_node.py" name="snapshots" output="screen">
    <rosparam param="times" subst_value="true">$(arg snapshot_times)</rosparam>
    <param name="out_dir" value="$(arg out_dir)/snapshots"/>
    <param name="rviz_config" value="$(dirname)/../config/rviz/scenario.rviz"/>
  </node>
</launch>
