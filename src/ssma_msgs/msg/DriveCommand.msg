# Drive-by-wire command to the vehicle (sim or robot).
# mode SPEED: the vehicle's speed controller produces the accelerator from `speed`.
# mode RAW:   accelerator, direction and brake are applied as given (the paper's
#             Acc. Ctrl and Clu. Ctrl), as a driver trying to free the vehicle would.
std_msgs/Header header
uint8 SPEED=0
uint8 RAW=1
uint8 mode

float32 speed            # m/s, signed (+ forward); SPEED mode
float32 steering_angle   # rad, front-axle steering angle (+ left); both modes
float32 accelerator      # [0, 1]; RAW mode
int8 direction           # +1 forward, -1 reverse, 0 neutral; RAW mode
float32 brake            # [0, 1]; RAW mode (SPEED mode brakes by itself)
