// TRACER X vehicle: a Bullet rigid chassis on four raycast wheels whose suspension,
// tyre forces, sinkage and rolling resistance come from the terrain under each wheel.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <memory>

#include "ssma_sim/physics_world.h"

namespace ssma_sim {

/// TRACER X parameters (defaults here; config/vehicle.yaml overrides). SI units.
struct VehicleConfig {
  double length = 1.30;                 //!< m
  double width = 0.77;                  //!< m
  double height = 1.00;                 //!< m
  double mass = 140.0;                  //!< kg
  double body_height = 0.42;            //!< m of the collision box
  double ground_clearance = 0.15;       //!< m, belly above flat ground at rest
  double wheelbase = 0.90;              //!< m
  double track = 0.64;                  //!< m
  double wheel_radius = 0.17;           //!< m
  double wheel_width = 0.16;            //!< m
  double wheel_inertia = 0.12;          //!< kg m^2 per wheel
  double suspension_stiffness = 6500;   //!< N/m per corner
  double suspension_damping = 480;      //!< N s/m per corner
  double suspension_travel = 0.10;      //!< m
  double motor_max_torque = 11.0;       //!< N m at the motor shaft
  double motor_base_speed = 230.0;      //!< rad/s: constant torque below, constant power above
  double motor_max_speed = 460.0;       //!< rad/s
  double gear_ratio = 9.0;              //!< motor turns per wheel turn
  double driveline_efficiency = 0.90;
  double motor_torque_constant = 0.11;  //!< N m / A
  double motor_no_load_current = 1.5;   //!< A
  double motor_resistance = 0.06;       //!< ohm
  double battery_voltage = 48.0;        //!< V
  double battery_resistance = 0.08;     //!< ohm
  double brake_max_torque = 140.0;      //!< N m per wheel
  double max_steering_angle = 0.50;     //!< rad
  double steering_rate = 1.5;           //!< rad/s
  double max_speed = 3.0;               //!< m/s
  double speed_kp = 0.6;                //!< accelerator per m/s
  double speed_ki = 0.8;                //!< accelerator per m
  double tire_longitudinal_stiffness = 10.0;  //!< per unit slip, in units of mu N
  double tire_lateral_stiffness = 8.0;        //!< per rad, in units of mu N
  double tire_contact_length = 0.06;  //!< m; roughness finer than this is bridged by the tyre
  double command_timeout = 0.5;         //!< s

  /// m of base_link (at axle height) above flat ground at rest.
  double baseHeight() const { return wheel_radius; }
  /// m from base_link to the front bumper.
  double bumperX() const { return 0.5 * length; }
};

/// Low-level actuator inputs (what the drive-by-wire board drives).
struct VehicleInput {
  double accelerator = 0.0;  //!< [0, 1]
  int direction = 0;         //!< +1 forward, -1 reverse, 0 neutral
  double brake = 1.0;        //!< [0, 1]
  double steering = 0.0;     //!< rad, requested front-axle angle
};

/// What a wheel feels and does in the last step.
struct WheelState {
  bool contact = false;
  double travel = 0.0;        //!< m of suspension compression from full extension
  double omega = 0.0;         //!< rad/s
  double slip = 0.0;          //!< longitudinal slip ratio in [-1, 1]
  double sinkage = 0.0;       //!< m
  double normal_force = 0.0;  //!< N
  double steer = 0.0;         //!< rad (front wheels)
  int patch = -1;             //!< patch under the wheel
  Eigen::Vector3d contact_point{0, 0, 0};
};

/// The TRACER X on a PhysicsWorld. Wheels 0..3: front-left, front-right, rear-left, rear-right.
class RaycastVehicle {
 public:
  RaycastVehicle(const VehicleConfig& config, PhysicsWorld* physics);
  ~RaycastVehicle();

  /// Places the vehicle at rest at (x, y, yaw), wheels on the ground.
  void reset(double x, double y, double yaw);
  void setInput(const VehicleInput& input) { input_ = input; }
  /// Computes and applies wheel forces for one step of `dt`; call before PhysicsWorld::step.
  void applyForces(double dt);

  Eigen::Isometry3d pose() const;            //!< base_link in map
  Eigen::Vector3d linearVelocity() const;    //!< m/s in map
  Eigen::Vector3d angularVelocity() const;   //!< rad/s in map
  double forwardSpeed() const;               //!< m/s along base_link x
  const std::array<WheelState, 4>& wheels() const { return wheels_; }
  const VehicleInput& input() const { return input_; }
  double steeringAngle() const { return steering_; }
  double motorTorque() const { return motor_torque_; }     //!< N m
  double motorSpeed() const { return motor_speed_; }       //!< rad/s
  double motorCurrent() const { return motor_current_; }   //!< A
  double batteryVoltage() const { return battery_voltage_; }  //!< V at the controller
  const VehicleConfig& config() const { return config_; }
  /// Wheel hardpoint (suspension top) in base_link.
  Eigen::Vector3d hardpoint(int i) const;

 private:
  double availableMotorTorque(double motor_speed) const;
  void updateSinkage(WheelState& w, const Patch& p, double vx, double dt) const;

  VehicleConfig config_;
  PhysicsWorld* physics_;
  std::unique_ptr<btCompoundShape> shape_;
  std::unique_ptr<btBoxShape> box_;
  std::unique_ptr<btDefaultMotionState> motion_;
  std::unique_ptr<btRigidBody> body_;
  std::array<WheelState, 4> wheels_{};
  std::array<double, 4> prev_travel_{};
  VehicleInput input_;
  double steering_ = 0.0;
  double motor_torque_ = 0.0;
  double motor_speed_ = 0.0;
  double motor_current_ = 0.0;
  double battery_voltage_ = 48.0;
  double static_travel_ = 0.05;
};

}  // namespace ssma_sim
