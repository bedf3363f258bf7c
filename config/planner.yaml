# Planner (ssma_planner, planner_node private parameters). Values here equal the defaults of
# ssma_planner::PlannerConfig / PlannerNodeConfig (a test checks it); keys are validated and a
# misspelt one stops the node with its full name. navigate.launch also loads, into the same
# namespace, config/vehicle.yaml (vehicle/), config/terrain.yaml (terrain_types: the ground of
# each mobility class for the vehicle model) and config/driver.yaml (recovery/: the stuck
# recovery, the same as the collection driver's).

# ---- node (ROS side) -------------------------------------------------------------------
map_frame: map
odom_topic: ground_truth/odom   # pose (via TF into map_frame) and speed of base_link; vo/odom for VO
control_rate: 10.0              # Hz of sim time of /cmd_drive (a simulator in lockstep sets it)
costs: costmap                  # costmap: /mobility/costmap (aware); ground_truth: the sim's classes (oracle); none (unaware)
obstacles: ground_truth         # obstacle cells (100) of /ground_truth/terrain
goal_tolerance: 1.5             # m
replan_period: 1.0              # s of sim time between global replans
blocked_lookahead: 8.0          # m of the path checked each cycle; blocked there: replan at once
max_path_deviation: 1.0         # m off the path: a new path from where the vehicle is
costmap_timeout: 10.0           # s without a costmap before the vehicle holds (costs: costmap)
goal_timeout: 300.0             # s on one goal before it is aborted
unreachable_timeout: 10.0       # s without a global plan before the goal is aborted
publish_passes: true            # planner/tilt_paths/deg_00 ... deg_40
backoff_distance: 2.0           # m reversed after a stop before ground ahead or with no forward path (0: never)
backoff_speed: 0.5              # m/s
backoff_turns: false            # true: reverse on the clear arc (straight or tightest) facing the cheapest way on (tried: no better)
keep_marks: true                # ground found too steep or soft stays lethal over the next goals (but near each goal); false: per goal
keep_marks_clear: 3.0           # m around a new goal where kept marks are cleared
slope_mark_length: 5.0          # m of ground ahead marked lethal after a stop before a slope beyond the vehicle
slope_mark_width: 6.0           # m, its width (with keep_marks: 13/20 aware goals against 10/20 with neither, 2.5 x 4)
heights_dir: ""                 # a sim ground-truth folder whose heights are known in advance (the oracle); "": none
goal_settle: 1.0                # s at rest after a goal is accepted (the vehicle settles after a reset); its time counts after
idle_hold: 0.0                  # s (wall) a sim in lockstep is held at the first idle tick until a goal comes (0: never)
idle_hold_from: 0.0             # s of sim time before the first such hold
costmap_sync: 0.0               # s: with costs costmap in lockstep, a tick waits for a costmap stamped tick - this (0: no wait)
costmap_sync_timeout: 30.0      # s (wall) it waits at most
grid:                           # the planner's lattice: the world (config/world.yaml), cells
  resolution: 0.25              # centred on multiples of resolution (map.yaml's grid anchor)
  size_x: 100.0
  size_y: 100.0
  center_x: 0.0
  center_y: 0.0

# ---- costs -----------------------------------------------------------------------------
cost:
  class_cost: [90.0, 40.0, 5.0] # the costmap's cost of each class (config/map.yaml grid/cost)
  unknown_class: medium         # class the vehicle model assumes on unexplored ground
  unaware_class: high           # ... everywhere, for the mobility-unaware planner
  unknown_cost: 20.0            # cost of an unexplored cell
  unknown_fill: 2.0             # m: an unexplored cell this near explored ones takes the nearest one's cost (0: never)
  weight: 200.0                 # extra cost a metre at a class cost: weight x (cost / 100) ^ exponent (low 106, medium 0.8); linear between classes
  exponent: 6.0

# ---- global planner (Hybrid A*) ---------------------------------------------------------
global:
  step: 0.75                    # m a motion primitive
  bin_size: 0.5                 # m, closed-set cells
  headings: 72
  steering_samples: 5
  min_turning_radius: 2.0       # m (the TRACER X turns in 1.65 m)
  clearance: 0.25               # m, footprint to obstacle
  goal_tolerance: 1.0           # m
  steering_penalty: 0.05
  steering_change_penalty: 0.1
  heuristic_weight: 1.2
  max_expansions: 300000
  slope_obstacles: true         # ground steeper than its class allows is an obstacle
  replace_ratio: 0.9            # a new plan replaces the current one when this much cheaper

# ---- timed elastic band -----------------------------------------------------------------
teb:
  horizon: 6.0                  # m of the global path in the band
  spacing: 0.3                  # m between poses
  max_speed: 1.5                # m/s cruise
  creep_speed: 0.5              # m/s on ground the vehicle model says does not hold it (above driver.yaml stuck_min_command)
  min_dt: 0.02                  # s
  min_turning_radius: 1.8       # m
  clearance: 0.25               # m
  iterations: 8                 # Ceres iterations a pass a cycle (the band starts warm)
  mobility_blur: 0.75           # m
  mobility_depth: 1.0           # cost growth a metre into a costly patch ...
  mobility_depth_cap: 2.0       # ... up to this depth (m)
  feasibility_horizon: 3.0      # m of band checked against the vehicle model
  unexplored_speed: 0.0         # m/s at most while the band's first unexplored_horizon m cross unexplored ground (0: no limit)
  unexplored_horizon: 3.0       # m
  low_stop_horizon: 3.0         # m of band where ground that does not hold the vehicle (low) stops it: back off, plan round (0: creep in)
  tolerance: 0.1
  weight_path: 1.0
  weight_path_along: 0.3
  weight_obstacle: 100.0
  weight_mobility: 3.0
  weight_infeasible: 3.0
  weight_kinematics: 200.0
  weight_turning: 50.0
  weight_forward: 50.0
  weight_speed: 20.0
  weight_acceleration: 5.0
  weight_time: 1.0

# ---- tilt passes ------------------------------------------------------------------------
tilt:
  passes: 9                     # 0, 5, ..., 40 deg
  step_deg: 5.0
  threads: 0                    # 0: one per core
  slope_tolerance_deg: 0.5
  slope_lookahead: 3.0          # m
  min_accel: 0.1                # m/s^2 of margin a held slope needs
