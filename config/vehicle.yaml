# TRACER X (electric ATV base) for the SSMA simulator. SI units; angles in rad.
# Loaded into the sim node's private namespace under `vehicle/`.
length: 1.30                 # m, bumper to bumper
width: 0.77                  # m
height: 1.00                 # m, ground to roof
mass: 140.0                  # kg, sprung + unsprung
body_height: 0.42            # m, height of the chassis box used for collisions
ground_clearance: 0.15       # m, belly above flat ground at rest
wheelbase: 0.90              # m
track: 0.64                  # m, wheel centre to wheel centre across
wheel_radius: 0.17           # m
wheel_width: 0.16            # m
wheel_inertia: 0.12          # kg m^2 per wheel, motor inertia through the gears included
suspension_stiffness: 6500.0 # N/m per corner
suspension_damping: 480.0    # N s/m per corner
suspension_travel: 0.10      # m, full travel
motor_max_torque: 11.0       # N m at the motor shaft: about 21 deg is the steepest climb
motor_base_speed: 230.0      # rad/s, constant torque below, constant power above
motor_max_speed: 460.0       # rad/s
gear_ratio: 9.0              # motor turns per wheel turn
driveline_efficiency: 0.90
motor_torque_constant: 0.11  # N m / A
motor_no_load_current: 1.5   # A
motor_resistance: 0.06       # ohm
battery_voltage: 48.0        # V, open circuit
battery_resistance: 0.08     # ohm
brake_max_torque: 140.0      # N m per wheel
max_steering_angle: 0.50     # rad at the front axle
steering_rate: 1.5           # rad/s
max_speed: 3.0               # m/s the speed controller accepts
speed_kp: 0.6                # accelerator per m/s of speed error
speed_ki: 0.8                # accelerator per m of integrated speed error
tire_longitudinal_stiffness: 10.0  # force/(mu N) per unit slip ratio, before saturation
tire_lateral_stiffness: 8.0        # force/(mu N) per rad of slip angle, before saturation
tire_contact_length: 0.06    # m; the tyre bridges roughness finer than its contact patch
command_timeout: 0.5         # s of sim time without a command before the vehicle brakes
