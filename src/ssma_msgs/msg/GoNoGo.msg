# A Go / No-Go event: the start of a segment whose condition differs from the last one.
std_msgs/Header header   # stamp: start of the segment
uint8 GO=0
uint8 NOGO_TRACTION=1    # accelerator applied, vibration dropped, wheels spin (paper eq. 1 and 3)
uint8 NOGO_TORQUE=2      # accelerator applied, vibration dropped, motor at its torque (eq. 1 and 2)
uint8 cause
uint8 mobility           # MobilityEstimate.LOW / MEDIUM / HIGH
float32 duration         # s the segment lasted (0 while it is still open)
geometry_msgs/Pose pose  # where the vehicle was, in header.frame_id
