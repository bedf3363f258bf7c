<!-- Replays an estimates bag (written by `ssma map-eval`) into three mobility maps, one per
     column of the paper's Table 3, under sim time:
       cnn/map       the CNN's BEV probabilities only        (/cnn/visual_probs)
       lstm/map      the LSTM's proprioceptive estimates only (/mobility/proprio)
       combined/map  proprioception + the self-supervised CNN (/mobility/proprio, /combined/visual_probs)
     Each map_node takes config/map.yaml. The BEV the probabilities are on is described by
     mobility/visual_geometry (remapped to /cnn/visual_geometry, /combined/visual_geometry)
     when the bag has it; the visual_* args (all four, or none) describe it for bags without:
     ssma map-eval passes each checkpoint's grid (ssma_learning.ros.messages.bev_geometry). ~save_map writes <out_dir>/<name>.ot, .bt and <out_dir>/<name>_grid/.
     player:=rosbag (the default) plays the bag with rosbag play (its clock) at `rate`; with
     pause:=true it starts paused until /play/pause_playback is called with data: false.
     player:=lockstep starts no player: `ssma map-eval` plays the bag itself, each input once
     the map_nodes fed by it have acknowledged the one before (~acknowledge), so that the
     maps are the same on every run (class evidence saturates: the order of the inputs
     matters); it calls each ~save_map when the bag has ended.
     snapshots:=true (the snapshots option of `ssma map-eval`): the combined map_node also publishes its
     markers (combined/mobility/markers), and map_snapshot_node.py waits for ~take to show
     them in rviz beside the ground truth (ground_truth: a terrain.yaml) and save the PNG in
     snapshot_dir (nodes/map_snapshot_node.py). -->
<launch>
  <arg name="bag"/>
  <arg name="out_dir" default="/tmp/ssma_map_replay"/>
  <arg name="rate" default="1.0"/>
  <arg name="pause" default="false"/>
  <arg name="player" default="rosbag"/>
  <arg name="lockstep" value="$(eval arg('player') == 'lockstep')"/>
  <arg name="visual_resolution" default=""/>
  <arg name="visual_x_min" default=""/>
  <arg name="visual_y_min" default=""/>
  <arg name="visual_ground_z" default=""/>
  <!-- the self-supervised CNN may be trained on another BEV grid -->
  <arg name="combined_visual_resolution" default="$(arg visual_resolution)"/>
  <arg name="combined_visual_x_min" default="$(arg visual_x_min)"/>
  <arg name="combined_visual_y_min" default="$(arg visual_y_min)"/>
  <arg name="combined_visual_ground_z" default="$(arg visual_ground_z)"/>
  <!-- the products are not needed here (~save_map builds the class grid itself) -->
  <arg name="publish_rate" default="0.2"/>
  <!-- the combined map's markers, for the snapshots: ssma map-eval has them published rarely, and at the end -->
  <arg name="combined_publish_rate" default="$(arg publish_rate)"/>
  <arg name="snapshots" default="false"/>
  <arg name="ground_truth" default=""/>
  <arg name="snapshot_dir" default="$(arg out_dir)/snapshots"/>

  <param name="use_sim_time" value="true"/>

  <group if="$(eval arg('player') == 'rosbag')">
    <node if="$(arg pause)" pkg="rosbag" type="play" name="play" args="--clock --pause -r $(arg rate) $(arg bag)"/>
    <node unless="$(arg pause)" pkg="rosbag" type="play" name="play" args="--clock -r $(arg rate) $(arg bag)"/>
  </group>

  <group ns="cnn">
    <node pkg="ssma_map" type="map_node" name="map">
      <rosparam command="load" file="$(dirname)/../config/map.yaml"/>
      <param name="map_path" value="$(arg out_dir)/cnn"/>
      <param name="publish_rate" type="double" value="$(arg publish_rate)"/>
      <param name="markers/enabled" value="false"/>
      <param name="acknowledge" value="$(arg lockstep)"/>
      <param if="$(arg lockstep)" name="tf_timeout" type="double" value="2.0"/>
      <param if="$(eval arg('visual_resolution') != '')" name="visual/resolution" type="double" value="$(arg visual_resolution)"/>
      <param if="$(eval arg('visual_x_min') != '')" name="visual/x_min" type="double" value="$(arg visual_x_min)"/>
      <param if="$(eval arg('visual_y_min') != '')" name="visual/y_min" type="double" value="$(arg visual_y_min)"/>
      <param if="$(eval arg('visual_ground_z') != '')" name="visual/ground_z" type="double" value="$(arg visual_ground_z)"/>
      <remap from="mobility/visual_probs" to="/cnn/visual_probs"/>
      <remap from="mobility/visual_geometry" to="/cnn/visual_geometry"/>
    </node>
  </group>

  <group ns="lstm">
    <node pkg="ssma_map" type="map_node" name="map">
      <rosparam command="load" file="$(dirname)/../config/map.yaml"/>
      <param name="map_path" value="$(arg out_dir)/lstm"/>
      <param name="publish_rate" type="double" value="$(arg publish_rate)"/>
      <param name="markers/enabled" value="false"/>
      <param name="acknowledge" value="$(arg lockstep)"/>
      <param if="$(arg lockstep)" name="tf_timeout" type="double" value="2.0"/>
      <remap from="mobility/proprio" to="/mobility/proprio"/>
    </node>
  </group>

  <group ns="combined">
    <node pkg="ssma_map" type="map_node" name="map">
      <rosparam command="load" file="$(dirname)/../config/map.yaml"/>
      <param name="map_path" value="$(arg out_dir)/combined"/>
      <param name="publish_rate" type="double" value="$(arg combined_publish_rate)"/>
      <param name="markers/enabled" value="$(arg snapshots)"/>
      <!-- every explored leaf of a 300 s drive (~180 000), with room to spare -->
      <param name="markers/max_voxels" type="int" value="2000000"/>
      <param name="acknowledge" value="$(arg lockstep)"/>
      <param if="$(arg lockstep)" name="tf_timeout" type="double" value="2.0"/>
      <param if="$(eval arg('combined_visual_resolution') != '')" name="visual/resolution" type="double" value="$(arg combined_visual_resolution)"/>
      <param if="$(eval arg('combined_visual_x_min') != '')" name="visual/x_min" type="double" value="$(arg combined_visual_x_min)"/>
      <param if="$(eval arg('combined_visual_y_min') != '')" name="visual/y_min" type="double" value="$(arg combined_visual_y_min)"/>
      <param if="$(eval arg('combined_visual_ground_z') != '')" name="visual/ground_z" type="double" value="$(arg combined_visual_ground_z)"/>
      <remap from="mobility/proprio" to="/mobility/proprio"/>
      <remap from="mobility/visual_probs" to="/combined/visual_probs"/>
      <remap from="mobility/visual_geometry" to="/combined/visual_geometry"/>
    </node>
  </group>

  <node if="$(arg snapshots)" pkg="ssma_eval" type="map_snapshot_node.py" name="map_snapshot" output="screen">
    <param name="out_dir" value="$(arg snapshot_dir)"/>
    <param name="ground_truth" value="$(arg ground_truth)"/>
    <param name="map_markers" value="/combined/mobility/markers"/>
    <param name="rviz_template" value="$(dirname)/../config/rviz/map_snapshot.rviz"/>
  </node>
</launch>
