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
  <arg name="goal_timeout" default="300.0"/>         <!-- s of sim time on one goal -->
  <!-- s of wall time the planner holds a sim in lockstep at its first idle tick until the next
       goal (ssma navigate: resets and goals at the same ticks every run); 0: no hold -->
  <arg name="idle_hold" default="0.0"/>
  <!-- a ground-truth folder whose heights the planner knows in advance (the oracle); "": none -->
  <arg name="heights_dir" default=""/>
  <!-- costs:=costmap only: the LSTM (ssma train-lstm), the frozen feature extractor (ssma
       train-cnn) and the combined model's head to start from (ssma train-ssl checkpoint.pt,
       copied: ssl_node saves its online head there) -->
  <arg name="lstm" default=""/>
  <arg name="extractor" default=""/>
  <arg name="head" default=""/>
  <!-- costs:=costmap: online: ssl_node trains the head while driving (real time only: its
       training and the map run beside the sim, not in its lockstep); frozen: visual_node
       segments every frame with the head as it is, map_node takes the inputs in stamp order and
       the planner waits for the costmap of each tick (costmap_sync), so that the sim may run as
       fast as the chain keeps up and a run repeats exactly -->
  <arg name="model" default="online"/>
  <!-- model:=frozen: Hz of stamp of map_node's costmaps and the planner's wait for them (s: at
       least a costmap period plus the slower input's, 0.1 s) -->
  <arg name="map_rate" default="5.0"/>
  <arg name="costmap_sync" default="0.5"/>
  <arg name="required" default="true"/>
  <!-- rviz snapshots (config/rviz/navigate.rviz) at these sim times into out_dir/snapshots -->
  <arg name="snapshots" default="false"/>
  <arg name="snapshot_times" default="[20.0]"/>
  <!-- the sim's real-time factor once the last snapshot is taken ("": keep real_time_factor) -->
  <arg name="snapshot_release_real_time_factor" default=""/>
  <arg name="out_dir" default="/tmp"/>
  <!-- a rosbag of the costmaps and the planner's plans (the sim's bag has only its own topics); "": none -->
  <arg name="planning_bag" default=""/>

  <include file="$(dirname)/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="camera" value="$(arg camera)"/>
    <arg name="world_config" value="$(arg world_config)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="lockstep" value="$(arg lockstep)"/>
    <!-- model:=frozen: the planner sends its ready message once the camera chain is up (three
         nodes loading torch: tens of seconds on a busy machine) -->
    <arg if="$(eval costs == 'costmap' and model == 'frozen')" name="lockstep_start_timeout" value="240.0"/>
    <!-- a planner holding the sim for its next goal (idle_hold) is not a silent driver -->
    <arg if="$(eval float(idle_hold) > 0)" name="lockstep_timeout" value="$(eval float(idle_hold) + 60.0)"/>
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
    <param name="goal_timeout" type="double" value="$(arg goal_timeout)"/>
    <param name="idle_hold" type="double" value="$(arg idle_hold)"/>
    <param name="idle_hold_from" type="double" value="3.0"/>  <!-- the camera chain's first window is full -->
    <param if="$(eval costs == 'costmap' and model == 'frozen')" name="costmap_sync" type="double"
           value="$(arg costmap_sync)"/>
    <param name="heights_dir" value="$(arg heights_dir)"/>
  </node>

  <include if="$(eval costs == 'costmap' and lstm != '' and model == 'online')" file="$(dirname)/ssl.launch">
    <arg name="lstm" value="$(arg lstm)"/>
    <arg name="extractor" value="$(arg extractor)"/>
    <arg name="checkpoint_path" value="$(arg head)"/>
    <arg name="autosave_period" value="0.0"/>
    <arg name="map" value="true"/>
  </include>

  <group if="$(eval costs == 'costmap' and lstm != '' and model == 'frozen')">
    <param name="use_sim_time" value="true"/>
    <node pkg="ssma_learning" type="proprio_node.py" name="proprio" output="screen">
      <param name="checkpoint" value="$(arg lstm)"/>
    </node>
    <node pkg="ssma_learning" type="visual_node.py" name="visual" output="screen">
      <param name="checkpoint" value="$(arg head)"/>
      <param name="image_queue" value="100"/>
    </node>
    <node pkg="ssma_map" type="map_node" name="map" output="screen">
      <rosparam command="load" file="$(dirname)/../config/map.yaml"/>
      <param name="ordered" value="true"/>
      <param name="publish_rate" value="$(arg map_rate)"/>
    </node>
  </group>

  <node if="$(arg snapshots)" pkg="ssma_eval" type="snapshot_node.py" name="snapshots" output="screen">
    <rosparam param="times" subst_value="true">$(arg snapshot_times)</rosparam>
    <param name="out_dir" value="$(arg out_dir)/snapshots"/>
    <param name="rviz_config" value="$(dirname)/../config/rviz/navigate.rviz"/>
    <param if="$(eval snapshot_release_real_time_factor != '')" name="release_real_time_factor"
           type="double" value="$(arg snapshot_release_real_time_factor)"/>
  </node>
  <node if="$(eval planning_bag != '')" pkg="rosbag" type="record" name="planning_record"
        args="-O $(arg planning_bag) /mobility/costmap /planner/global_plan /planner/path /planner/max_tilt"/>
</launch>
