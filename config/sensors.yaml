# Sensors of the simulated TRACER X. Loaded under the sim node's `sensors/`.
imu:
  rate: 100.0                # Hz
  accel_noise: 0.03          # m/s^2, white noise standard deviation per sample
  gyro_noise: 0.002          # rad/s
  accel_bias: 0.05           # m/s^2, standard deviation of the turn-on bias
  gyro_bias: 0.002           # rad/s
  accel_bias_walk: 0.001     # m/s^2/sqrt(s)
  gyro_bias_walk: 0.0001     # rad/s/sqrt(s)
  mount_x: 0.0               # m in base_link
  mount_y: 0.0
  mount_z: 0.10
state_rate: 50.0             # Hz of /vehicle/state
odom_rate: 50.0              # Hz of /ground_truth/odom and odom->base_link
gps:
  rate: 5.0                  # Hz
  noise: 0.5                 # m, horizontal standard deviation
  latitude: 46.8139          # deg at the map origin
  longitude: -71.2080
  altitude: 120.0            # m
camera:
  enabled: true
  width: 320
  height: 240
  horizontal_fov_deg: 60.0
  rate: 10.0                 # Hz
  mount_x: 0.60              # m ahead of base_link
  mount_y: 0.0
  mount_z: 0.78              # m above base_link (base_link is at axle height)
  view_start_ahead_of_bumper: 2.0   # m: sets the downward pitch (paper: about 2 m)
  near_clip: 0.1
  far_clip: 120.0
