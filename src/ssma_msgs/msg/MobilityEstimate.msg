# A mobility class estimate for the ground at `pose` (the footprint it applies to).
std_msgs/Header header            # stamp: time of the newest sample used; frame_id: frame of `pose`
uint8 LOW=0
uint8 MEDIUM=1
uint8 HIGH=2
uint8 label                       # argmax of probabilities: LOW, MEDIUM or HIGH
float32[3] probabilities          # P(low), P(medium), P(high), summing to 1
geometry_msgs/Pose pose           # vehicle pose the estimate applies to, in header.frame_id
float32 window_start              # s, sim time of the first sample of the window
float32 window_end                # s, sim time of the last sample of the window
