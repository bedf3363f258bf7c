<!-- Online self-supervision on top of a running simulator (sim.launch, collect.launch) or of a
     bag played with its clock published (rosbag play's clock option): proprio_node classifies the terrain
     under the vehicle with the LSTM of `lstm`; ssl_node trains the BEV segmenter's head over the
     frozen feature extractor of `extractor` from those estimates and publishes mobility/bev,
     mobility/visual and mobility/visual_probs from the current head; with map:=true a map_node
     fuses both into the mobility map (the BEV's grid comes from ssl_node, latched on
     mobility/visual_geometry).
     ssl_node's services: /ssl/save, /ssl/load (both on `checkpoint_path`), /ssl/pause,
     /ssl/resume (std_srvs/Trigger). Poses come from TF map -> base_link. -->
<launch>
  <arg name="lstm"/>                                 <!-- ssma train-lstm checkpoint.pt -->
  <arg name="extractor"/>                            <!-- ssma train-cnn checkpoint.pt (other worlds) -->
  <arg name="checkpoint_path" default=""/>           <!-- "": $ROS_HOME/ssl_node.pt -->
  <arg name="autosave_period" default="60.0"/>       <!-- s of sim time; 0: off -->
  <arg name="train_budget" default="0.5"/>           <!-- share of one core for training -->
  <arg name="map" default="false"/>
  <arg name="map_path" default=""/>                  <!-- map_node ~save_map base name -->

  <param name="use_sim_time" value="true"/>

  <node pkg="ssma_learning" type="proprio_node.py" name="proprio" output="screen">
    <param name="checkpoint" value="$(arg lstm)"/>
  </node>

  <node pkg="ssma_learning" type="ssl_node.py" name="ssl" output="screen">
    <param name="extractor" value="$(arg extractor)"/>
    <param name="checkpoint_path" value="$(arg checkpoint_path)"/>
    <param name="autosave_period" type="double" value="$(arg autosave_period)"/>
    <param name="train_budget" type="double" value="$(arg train_budget)"/>
  </node>

  <node if="$(arg map)" pkg="ssma_map" type="map_node" name="map" output="screen">
    <rosparam command="load" file="$(dirname)/../config/map.yaml"/>
    <param name="map_path" value="$(arg map_path)"/>
  </node>
</launch>
