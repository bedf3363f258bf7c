# Proprioceptive state of the vehicle, as its drive-by-wire controller reports it.
# header.frame_id is base_link; header.stamp is the sim (or robot) time of the sample.
std_msgs/Header header

float32 motor_torque        # N*m at the motor shaft, signed (+ drives forward)
float32 motor_current       # A drawn by the traction motor
float32 battery_voltage     # V at the motor controller input
float32 motor_speed         # rad/s of the motor shaft, signed
float32 accelerator         # [0, 1] accelerator input actually applied (the paper's Acc. Ctrl)
int8 direction              # +1 forward, -1 reverse, 0 neutral (the paper's Clu. Ctrl)
float32 brake               # [0, 1] brake input applied
float32 steering_angle      # rad, measured front-axle steering angle (+ left)
float32 speed               # m/s, forward speed of base_link over ground (ground truth in sim)

# Per-wheel arrays, in the order front-left, front-right, rear-left, rear-right.
float32[4] wheel_rpm         # rev/min, signed (+ rolls forward)
float32[4] suspension_travel # m, compression from full extension (0 = fully extended)
float32[4] wheel_slip        # longitudinal slip ratio (omega*r - v)/max(|omega*r|, |v|), in [-1, 1]
float32[4] sinkage           # m the wheel has sunk into deformable ground (0 on hard ground)
bool[4] wheel_contact        # wheel touches the ground
