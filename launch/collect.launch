<!-- Data collection: simulator + driver between random goals, recorded to a rosbag by the
     simulator itself. -->
<launch>
  <arg name="seed" default="1"/>
  <arg name="real_time_factor" default="0.0"/>
  <arg name="duration" default="300.0"/>
  <arg name="out_dir" default="/tmp/ssma_collect"/>
  <arg name="camera" default="true"/>
  <arg name="record" default="true"/>
  <!-- Strict lockstep, s of sim time of the driver's control period (its 20 Hz): at each
       tick the sim waits for the driver's command of that instant, so the same seed gives
       the same drive, and the same bag, on any load. -->
  <arg name="lockstep" default="0.05"/>
  <!-- false when a visual odometry node owns odom -> base_link -->
  <arg name="publish_ground_truth_tf" default="true"/>

  <include file="$(dirname)/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="lockstep" value="$(arg lockstep)"/>
    <arg name="camera" value="$(arg camera)"/>
    <arg name="stop_after" value="$(arg duration)"/>
    <arg name="ground_truth_dir" value="$(arg out_dir)/ground_truth"/>
    <arg name="stats_file" value="$(arg out_dir)/sim_stats.json"/>
    <!-- Every message the sim publishes, and every command it receives, written as it is
         published: nothing is lost to a recorder that cannot keep up. -->
    <arg name="bag" value="$(eval arg('out_dir') + '/collect.bag' if arg('record') else '')"/>
    <arg name="spawn" value="random"/>
    <arg name="publish_ground_truth_tf" value="$(arg publish_ground_truth_tf)"/>
  </include>

  <node pkg="ssma_sim" type="driver_node.py" name="driver" output="screen">
    <rosparam command="load" file="$(dirname)/../config/driver.yaml"/>
    <param name="seed" value="$(arg seed)"/>
  </node>
</launch>
