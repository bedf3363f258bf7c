<!-- The full online stack for `ssma soak` (scripts/soak.sh): the simulator with its camera and
     the driver in lockstep (collect.launch, no bag), proprio_node, ssl_node training online
     (autosave every minute of sim time to out_dir/ssl.pt) and map_node (~save_map to
     out_dir/map). -->
<launch>
  <arg name="seed" default="7"/>
  <arg name="duration" default="7260.0"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="out_dir" default="/tmp/ssma_soak"/>
  <arg name="lstm"/>
  <arg name="extractor"/>

  <include file="$(dirname)/collect.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="duration" value="$(arg duration)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="out_dir" value="$(arg out_dir)"/>
    <arg name="record" value="false"/>
  </include>

  <include file="$(dirname)/ssl.launch">
    <arg name="lstm" value="$(arg lstm)"/>
    <arg name="extractor" value="$(arg extractor)"/>
    <arg name="checkpoint_path" value="$(arg out_dir)/ssl.pt"/>
    <arg name="autosave_period" value="60.0"/>
    <arg name="map" value="true"/>
    <arg name="map_path" value="$(arg out_dir)/map"/>
  </include>
</launch>
