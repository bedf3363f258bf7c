# Mobility map (ssma_map, map_node private parameters). Values not given here take the
# defaults of ssma_map::MapConfig (include/ssma_map/map_config.h); keys are validated and a
# misspelt one stops the node with its full name.
resolution: 0.1                 # m, octree leaf size

occupancy:                      # OctoMap sensor model for /vo/points
  prob_hit: 0.7
  prob_miss: 0.4
  clamp_min: 0.4                # free space saturates at first sight, so air prunes (memory)
  clamp_max: 0.97
  max_range: 15.0               # m; longer rays clear space up to here only
  mark_unknown_free: false      # rays clear voxels the map holds, create none in unknown space (memory)

fusion:
  class_prior: [0.3333333, 0.3333334, 0.3333333]   # P(low, medium, high) before any evidence
  prob_floor: 0.02
  proprio_weight: 1.0           # the proprioceptive estimate is the reference ...
  visual_weight: 0.3            # ... one camera frame counts for less
  class_clamp: 7.0              # nats; keeps the map able to change its mind
  visual_clamp: 2.0             # nats the camera alone can reach
  visual_on_proprio_scale: 0.1  # camera weight on ground the vehicle has driven over
  visual_max_range: 8.0         # m from the BEV frame origin
  surface_search: 0.3           # m up/down a column to find the occupied ground voxel
  proprio_marks_ground: true
  prune_tolerance: 2            # 1/32 nat

# footprint/ (length, width, offset_x, base_height): MapConfig's defaults are config/vehicle.yaml's
# length, width and wheel_radius (ssma_map's test_config.cpp checks that they agree); set it
# here only for another vehicle than the one the simulator drives.

grid:                           # /mobility/grid, /mobility/costmap and the saved class grid
  # The simulator's ground-truth lattice (config/world.yaml: 0.25 m, a cell centred on the
  # world origin), so the saved grid compares cell by cell with terrain_class.png.
  resolution: 0.25
  anchor_x: 0.0
  anchor_y: 0.0
  cost: [90, 40, 5]             # low, medium, high mobility; unexplored cells are -1
  expected_cost: true           # probability-weighted mean of the class costs

# ---- node (ROS side) -------------------------------------------------------------------
map_frame: map
publish_rate: 1.0               # Hz of /mobility/grid, /mobility/costmap, /mobility/markers
tf_timeout: 0.1                 # s to wait for a transform before an input is skipped
acknowledge: false              # publish ~inputs_processed after every input (ssma map-eval's lockstep replay)
sensor_frame: ""                # frame of the cloud's sensor origin ("": the cloud's own frame)
map_path: ""                    # base name for ~save_map ("": $ROS_HOME/ssma_map)
load_path: ""                   # .ot loaded at start ("": start empty); a corrupt file stops the node
resume: false                   # without load_path: load map_path.ot at start when it exists (a respawned node)
autosave_period: 0.0            # s of ROS time between automatic ~save_map of a changed map (0: off)
max_stamp_age: 5.0              # s an input's stamp may lag behind ROS time, else skipped ("stale stamp")
max_stamp_lead: 1.0             # s it may run ahead of ROS time, else skipped ("future stamp")
# The BEV's geometry comes with it (mobility/visual_geometry, published by visual_node and
# ssl_node). Only for visual_probs recorded without that topic, give all of it here:
# visual: {resolution: 0.05, x_min: 2.65, y_min: -3.2, ground_z: -0.17}   # m, BevGrid
markers:
  enabled: true
  max_voxels: 200000            # cap on the cubes sent per update
