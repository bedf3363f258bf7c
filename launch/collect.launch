<!-- Data collection: simulator + driver between random goals + a rosbag of every topic. -->
<launch>
  <arg name="seed" default="1"/>
  <arg name="real_time_factor" default="0.0"/>
  <arg name="duration" default="300.0"/>
  <arg name="out_dir" default="/tmp/ssma_collect"/>
  <arg name="camera" default="true"/>
  <arg name="record" default="true"/>
  <!-- The sim waits for the driver's next command rather than run more than this many
       s of sim time past it: the drive does not depend on how loaded the machine is. -->
  <arg name="lockstep" default="0.1"/>
  <!-- rosbag has no flow control: when the machine is loaded the simulator yields to it
       (and waits for the driver in lockstep), so that the bag loses no messages. -->
  <arg name="sim_nice" default="5"/>

  <include file="$(dirname)/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="lockstep" value="$(arg lockstep)"/>
    <arg name="launch_prefix" value="nice -n $(arg sim_nice)"/>
    <arg name="camera" value="$(arg camera)"/>
    <arg name="stop_after" value="$(arg duration)"/>
    <arg name="ground_truth_dir" value="$(arg out_dir)/ground_truth"/>
    <arg name="stats_file" value="$(arg out_dir)/sim_stats.json"/>
    <arg name="spawn" value="random"/>
  </include>

  <node pkg="ssma_sim" type="driver_node.py" name="driver" output="screen">
    <rosparam command="load" file="$(dirname)/../config/driver.yaml"/>
    <param name="seed" value="$(arg seed)"/>
  </node>

  <node if="$(arg record)" pkg="rosbag" type="record" name="record"
        args="-a --lz4 -O $(arg out_dir)/collect.bag"/>
</launch>
