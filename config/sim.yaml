# Simulation loop of sim_node (private parameters).
physics_rate: 400.0          # Hz of the physics step
clock_rate: 100.0            # Hz of /clock
real_time_factor: 0.0        # 0: as fast as possible; 1: real time; k: k times real time
publish_ground_truth_tf: true   # false when visual odometry owns odom->base_link
stop_after: 0.0              # s of sim time after which the node exits (0: never)
lockstep: 0.0                # s of sim time of a driver's control period; at each multiple the sim holds
                             # until it has the command stamped with that instant (0: off;
                             # collect.launch: 0.05, the driver's 20 Hz)
lockstep_timeout: 30.0       # s of wall time a tick waits for a silent but connected driver
lockstep_start_timeout: 30.0 # s of wall time it waits, at sim time 0, for the driver's ready message
spawn: origin                # origin | random
