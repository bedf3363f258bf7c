# SSMA learning: the Go/No-Go labeler, datasets and training protocols.
# Defaults live in the ssma_learning dataclasses (LabelerConfig, SimFeatureConfig,
# CsvConfig, ProtocolConfig); the values here override them, and an unknown key fails
# by name. The model presets (default, paper) live in ssma_learning/presets.py.

# Paper eq. 1-5 (section II.C). Choices the paper leaves open:
# - v(t) is the IMU's linear_acceleration.z minus its mean over the window (gravity and
#   the slope's share of it are not vibration); V_RMS is its RMS over the window.
# - Eq. 1 reads "V_RMS(t_i) < 1/2 V_RMS of the window shifted by w". Taken literally
#   (against the next window) it flags the quiet window before vibration rises: a start.
#   What the paper detects is a drop "due to the immobilization", so the tested window
#   is the later one: window k is compared with the window one w earlier, and while the
#   drop lasts the reference stays latched to the last window where the vehicle moved.
# - "Accelerator applied" and the thresholds of eq. 2-5 use the peak_quantile of the
#   window's accelerator and |motor torque| ("peak motor torque"; |.|: reverse attempts).
# - Eq. 4-5 (half thresholds) "split the rest": every window that is not a No-Go is
#   medium when its accelerator or torque reaches half the No-Go threshold, else high
#   (medium_requires_main: false). The other reading (only windows where eq. 1 holds, as
#   the paper's 615 = 205 + 190 + 220 suggests) was measured worse, on 10 camera-less
#   worlds of 300 s (seeds 41-50, before terrain.yaml's calibration): its medium class is
#   rare (8 % of windows) and hardly related to the terrain under the vehicle (5 % of
#   medium-terrain windows), and the LSTM's mean recall on held-out worlds is 74.3 %; this
#   reading gives 83.4 %, and 46 % of medium-terrain windows are labeled medium. With the
#   calibrated terrain, medium ground is where the accelerator sits between the half and
#   the full threshold while moving: only this reading labels it medium.
# - The vehicle state (50 Hz) is held onto the IMU stamps (100 Hz): controller outputs.
labeler:
  window: 1.0                  # s, w: window length and eq. 1's shift
  hop: 0.5                     # s between window starts (window = a whole number of hops)
  drop_ratio: 0.5              # eq. 1's 1/2
  latch_reference: true        # keep the last moving window as reference while stuck
  min_reference_rms: 0.05      # m/s^2: a reference this quiet (at rest) detects no drop
  accelerator_applied: 0.05    # accelerator statistic above which it is applied ("> 0")
  accelerator_threshold: 0.8   # eq. 3 (eq. 4: 0.4)
  torque_threshold: 9.9        # N m, eq. 2 (eq. 5: 4.95); 0.9 x motor_max_torque (vehicle.yaml)
  peak_quantile: 0.9           # quantile of accelerator and |torque| over a window
  spin_wheel_speed: 0.5        # m/s wheel surface speed: a No-Go this fast is traction; 0 off
  medium_requires_main: false  # true: eq. 4-5 only where eq. 1 holds
  min_coverage: 0.8            # fraction of a window's IMU samples needed to label it
  max_gap: 5.0                 # s of windows lost to a gap (a bag that dropped messages) that a
                               # latched stop survives: missing data is no sign of moving

# Features of the simulator datasets (one row per IMU sample): 7 inertial readings
# (body-frame acceleration and angular rate, pitch from the orientation) and the two
# state signals the labels are defined by (eq. 2-5), held onto the IMU stamps.
sim_features:
  names: [ax, ay, az, wx, wy, wz, pitch, accelerator, motor_torque]

# Real logs in the BorealTC layout: columns by header name, rates from the time column.
csv:
  imu_columns: [wx, wy, wz, ax, ay, az]
  pro_columns: [curL, curR, velL, velR]
  time_column: time
  pro_resampling: linear       # wheel side (~6.5 Hz) onto the IMU time base: linear or hold
  rate: 0.0                    # Hz of the common time base; 0: the median IMU rate

# Protocols of `ssma train-lstm` (kfold5 is the BorealTC paper's).
protocol:
  partition: 5.0               # s, runs are cut into partitions this long
  window: 1.7                  # s, classified window
  stride: 0.1                  # s between test windows inside a partition
  folds: 5
