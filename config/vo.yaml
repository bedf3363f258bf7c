# Monocular visual odometry (ssma_vo, vo_node private parameters; vo_run reads the same
# file). Values not given here take the defaults of ssma_vo::VoConfig
# (include/ssma_vo/visual_odometry.h); keys are validated and a misspelt or out-of-range one
# stops the node with its full name. Pixel sizes are for a 320 px wide image and scale with
# the width. base_to_camera is not a parameter: vo_node takes base_link -> camera from TF,
# vo_run from its flags.

scale_source: ground            # ground | wheel (/vehicle/state speed) | both | none (scale-free)
# camera_height (m of the optical centre over the ground at rest): vo_node's default is the
# camera's z in base_link from TF plus base_height below (the simulator: 0.78 + 0.17 m);
# giving it here replaces that. vo_run's default is VoConfig's 0.95 m, the simulator's.

# ---- tracking ------------------------------------------------------------------------------
equalize: true                  # contrast-limited histogram equalisation of the grey image first
max_features: 250               # tracked corners kept
min_feature_distance: 8.0       # px between corners
corner_quality: 0.005           # goodFeaturesToTrack quality level
klt_window: 15                  # px, odd
klt_levels: 3                   # pyramid levels above the image
klt_max_fb_error: 1.0           # px, forward-backward check of a track
ransac_px: 1.5                  # px, PnP / essential-matrix inlier threshold
min_inliers: 20                 # PnP inliers below which tracking is lost

# ---- initialisation ------------------------------------------------------------------------
init_parallax_px: 12.0          # px of median flow before the two-view start
init_min_points: 50             # triangulated points a map starts with
init_wheel_ratio: 1.5           # a start moving more than this x the wheels' distance (+0.2 m) is refused (0: off)
wheel_max_speed: 3.5            # m/s: wheels faster (TRACER X: 3 m/s top speed + slip) spin; an untracked pose is held (0: off)
min_triangulation_deg: 0.5      # deg, ray angle of a new point (1.0: 2.6 times the tracking losses)
still_px: 0.3                   # px of median flow below which the camera did not move (pose held)

# ---- keyframes and bundle adjustment -------------------------------------------------------
keyframe_parallax_px: 14.0      # px of median flow since the last keyframe for a new one ...
keyframe_tracked_ratio: 0.6     # ... or fewer tracked map points than this share ...
keyframe_max_interval: 1.0      # ... or this many s since the last one (when moving)
window: 7                       # keyframes in the sliding-window bundle adjustment
ba_iterations: 8
huber_px: 1.5                   # px, robust loss of the reprojection residuals

# ---- metric scale --------------------------------------------------------------------------
ground_max_depth: 10.0          # m ahead: points used for the ground plane
ground_max_tilt_deg: 15.0       # fitted plane's normal off the vehicle's up
ground_inlier: 0.04             # m, plane inlier distance (RANSAC)
ground_min_points: 12           # inliers for a plane
ground_min_parallax_deg: 1.0    # deg, ray angle of a triangulated point used for the plane
ground_filter_frames: 7         # keyframes whose median camera_height / fitted height rescales the window
ground_max_step: 0.05           # largest relative scale change at one keyframe
ground_residuals: false         # also a ground-height residual per point in the BA (ran away on the sim)
ground_sigma: 0.02              # m, ground height residual's standard deviation
wheel_sigma: 0.05               # relative, wheel distance residual's standard deviation

# ---- frame checks (a rejected frame's pose is propagated, counted by issue on /diagnostics) --
min_frame_mean: 8.0             # grey mean below: black frame
max_frame_mean: 247.0           # above: saturated frame
min_corners: 15                 # corners a keyframe finds below: textureless (reported, still tracked)
blur_ratio: 0.2                 # Laplacian variance below this share of the recent median: blurred
dropped_gap: 1.8                # stamp gap over this many frame periods: frames dropped upstream

# ---- node (ROS side) -----------------------------------------------------------------------
odom_frame: odom
base_frame: base_link
camera_frame: ""                # camera frame in TF ("": the images' frame_id)
publish_tf: true                # broadcast odom -> base_link (the simulator: publish_ground_truth_tf false)
initial_pose: identity          # identity: odom starts at base_link; ground_truth: at /ground_truth/odom's
                                # pose at the first frame (the simulator: VO's odom is the truth's odom)
initial_pose_tolerance: 0.1     # s between the first frame and the ground-truth odometry around it
base_height: 0.17               # m of base_link over the ground (axle height: vehicle.yaml's wheel_radius)
points_rate: 0.0                # Hz of /vo/points (0: at every keyframe)
trajectory_file: ""             # TUM trajectory of base_link in odom, rewritten atomically ("": none)
trajectory_period: 5.0          # s (wall) between rewrites, and once more at shutdown
wheel_max_age: 0.25             # s: a /vehicle/state speed farther than this from a frame is not used
