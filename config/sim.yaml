# Simulation loop of sim_node (private parameters).
physics_rate: 400.0          # Hz of the physics step
clock_rate: 100.0            # Hz of /clock
real_time_factor: 0.0        # 0: as fast as possible; 1: real time; k: k times real time
publish_ground_truth_tf: true   # false when visual odometry owns odom->base_link
stop_after: 0.0              # s of sim time after which the node exits (0: never)
lockstep: 0.0                # s of sim time it may run past the newest stamped DriveCommand, then it
                             # waits for the next one (0: never waits; collect.launch: 0.1)
lockstep_timeout: 1.0        # s of wall time it waits before running on without the driver
lockstep_start_timeout: 20.0 # s of wall time it waits, before the first step, for a cmd_drive publisher
spawn: origin                # origin | random
