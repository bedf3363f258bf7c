# Random-goal driver of the data-collection runs (driver_node's private parameters).
# Defaults live in ssma_sim.driver.DriverConfig; the values here override them.
# The world size and the vehicle's wheelbase, max_steering_angle and max_speed are
# read from the simulator's /sim/world and /sim/vehicle; the seed from the launch.
rate: 20.0                   # Hz of sim time at which /cmd_drive is published
reset_timeout: 10.0          # s (wall) to wait for /sim/reset_vehicle

goal_margin: 8.0             # m kept between goals and the world's edge
goal_min_distance: 15.0      # m, nearest a new goal may be
goal_max_distance: 45.0      # m, farthest a new goal may be
goal_attempts: 200           # random draws to find a goal within those distances
goal_tolerance: 2.0          # m, a goal this close is reached
goal_timeout: 90.0           # s of sim time on one goal before a new one is picked

cruise_speed: 1.5            # m/s on a straight line
turn_speed_fraction: 0.5     # fraction of cruise_speed kept at full steering lock
lookahead: 3.0               # m, pure-pursuit lookahead along the line to the goal
avoid_obstacles: true        # steer around the trees and rocks of ground_truth/terrain
obstacles_timeout: 10.0      # s (wall) the vehicle is held until that grid arrives
avoid_clearance: 1.0         # m from an obstacle cell to the vehicle's centre line
avoid_horizon: 5.0           # m of each candidate steering arc checked
avoid_arcs: 15               # candidate steering angles, evenly from -max to +max
avoid_backoff: 1.0           # m: even the freest arc blocked this near -> reverse, wheels the other way (0: off)
avoid_resume: 2.0            # m of free arc ahead that ends the back-off
backoff_speed: 0.5           # m/s reversing while backing off

stuck_min_command: 0.3       # m/s: a commanded speed above this that does not move it...
stuck_max_speed: 0.1         # m/s: ...with |speed| below this...
stuck_time: 1.5              # s: ...for this long means stuck

tooth_period: 1.0            # s, one sawtooth ramp of the accelerator from 0 to the top
teeth_per_direction: 3       # ramps before the direction (clutch) changes
recovery_accelerator: 1.0    # accelerator [0, 1] at the top of a ramp
free_speed: 0.3              # m/s: |speed| above this...
free_time: 1.0               # s: ...for this long means free again (back to driving)
recovery_timeout: 12.0       # s of recovery before the driver gives the goal up (two forward-reverse cycles)
resets_after_giveups: 1      # consecutive give-ups after which the vehicle is reset (a new part of the world)
