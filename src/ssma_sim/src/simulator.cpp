#include "ssma_sim/simulator.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace ssma_sim {

namespace {
bool finite(double v) { return std::isfinite(v); }
}  // namespace

bool DriveCommand::valid() const {
  if (!finite(speed) || !finite(steering) || !finite(accelerator) || !finite(brake)) return false;
  if (mode != Speed && mode != Raw) return false;
  if (mode == Raw && (accelerator < 0.0 || accelerator > 1.0 || brake < 0.0 || brake > 1.0)) return false;
  return direction >= -1 && direction <= 1;
}

int Simulator::period(double physics_rate, double rate) {
  return std::max(1, static_cast<int>(std::lround(physics_rate / rate)));
}

Simulator::Simulator(const SimulatorConfig& config)
    : Simulator(config, TerrainGenerator(config.world, config.terrain_types).generate()) {}

Simulator::Simulator(const SimulatorConfig& config, World world)
    : config_(config),
      world_(std::move(world)),
      camera_(config.sensors.camera, config.vehicle.bumperX(), config.vehicle.baseHeight()),
      imu_noise_(config.sensors.imu, config.world.seed),
      gps_(config.sensors.gps, config.world.seed),
      reset_rng_(config.world.seed ^ 0x77ULL) {
  physics_ = std::make_unique<PhysicsWorld>(world_);
  vehicle_ = std::make_unique<RaycastVehicle>(config_.vehicle, physics_.get());
  const double pr = config_.sim.physics_rate;
  clock_period_ = period(pr, config_.sim.clock_rate);
  imu_period_ = period(pr, config_.sensors.imu.rate);
  state_period_ = period(pr, config_.sensors.state_rate);
  odom_period_ = period(pr, config_.sensors.odom_rate);
  gps_period_ = period(pr, config_.sensors.gps.rate);
  camera_period_ = period(pr, config_.sensors.camera.rate);
  std::string message;
  if (!reset(config_.sim.spawn == "random", 0.0, 0.0, 0.0, &message)) throw std::runtime_error(message);
}

bool Simulator::command(const DriveCommand& cmd) {
  if (!cmd.valid()) return false;
  if (cmd.mode != command_.mode) speed_integral_ = 0.0;
  command_ = cmd;
  command_time_ = time();
  return true;
}

bool Simulator::watchdogActive() const { return time() - command_time_ > config_.vehicle.command_timeout; }

void Simulator::applyDriveInput(double dt) {
  const VehicleConfig& vc = config_.vehicle;
  VehicleInput in;
  in.steering = command_.steering;
  if (watchdogActive()) {
    in.accelerator = 0.0;
    in.direction = 0;
    in.brake = 1.0;
    speed_integral_ = 0.0;
  } else if (command_.mode == DriveCommand::Raw) {
    in.accelerator = command_.accelerator;
    in.direction = command_.direction;
    in.brake = command_.brake;
  } else {
    // Speed mode: a PI controller on |speed| produces the accelerator; it brakes to stop
    // or when far too fast.
    const double target = std::clamp(command_.speed, -vc.max_speed, vc.max_speed);
    if (std::abs(target) < 0.05) {
      in.brake = 1.0;
      speed_integral_ = 0.0;
    } else {
      in.direction = target > 0 ? 1 : -1;
      const double error = std::abs(target) - in.direction * vehicle_->forwardSpeed();
      speed_integral_ = std::clamp(speed_integral_ + error * dt, 0.0, 1.0 / vc.speed_ki);
      in.accelerator = std::clamp(vc.speed_kp * error + vc.speed_ki * speed_integral_, 0.0, 1.0);
      in.brake = error < -0.3 ? std::clamp(-0.5 * error, 0.0, 1.0) : 0.0;
      if (in.brake > 0) in.accelerator = 0.0;
    }
  }
  vehicle_->setInput(in);
}

SensorEvents Simulator::step() {
  const double dt = 1.0 / config_.sim.physics_rate;
  applyDriveInput(dt);
  vehicle_->applyForces(dt);
  physics_->step(dt);
  ++steps_;

  const Eigen::Isometry3d T = vehicle_->pose();
  const Eigen::Vector3d w = vehicle_->angularVelocity();
  gyro_sum_ += T.linear().transpose() * w;
  ++gyro_count_;

  SensorEvents ev;
  ev.clock = steps_ % clock_period_ == 0;
  ev.state = steps_ % state_period_ == 0;
  ev.odom = steps_ % odom_period_ == 0;
  ev.gps = steps_ % gps_period_ == 0;
  ev.camera = config_.sensors.camera.enabled && steps_ % camera_period_ == 0;
  ev.imu = steps_ % imu_period_ == 0;
  if (ev.imu) {
    // Mean acceleration of the IMU point over the sample period (a box anti-alias
    // filter), plus gravity's reaction: the specific force REP 145 asks for.
    const double period_s = imu_period_ * dt;
    const Eigen::Vector3d lever = T.linear() * baseToImu().translation();
    const Eigen::Vector3d v_imu = vehicle_->linearVelocity() + w.cross(lever);
    const Eigen::Vector3d accel = (v_imu - imu_velocity_start_) / period_s + Eigen::Vector3d(0, 0, 9.81);
    imu_velocity_start_ = v_imu;
    imu_.orientation = Eigen::Quaterniond(T.linear());
    imu_.linear_acceleration = T.linear().transpose() * accel;
    imu_.angular_velocity = gyro_sum_ / gyro_count_;
    gyro_sum_.setZero();
    gyro_count_ = 0;
    imu_noise_.apply(&imu_, period_s);
  }
  return ev;
}

bool Simulator::reset(bool random, double x, double y, double yaw, std::string* message) {
  const double max_slope = 12.0 * M_PI / 180.0;
  const double clearance = 0.5 * config_.vehicle.length + 0.5;
  auto freePose = [&](double px, double py) {
    return world_.inside(px, py, 3.0) && !world_.blocked(px, py, clearance) && world_.slope(px, py) < max_slope;
  };
  if (random) {
    std::uniform_real_distribution<double> ux(world_.minX() + 5, world_.maxX() - 5);
    std::uniform_real_distribution<double> uy(world_.minY() + 5, world_.maxY() - 5);
    std::uniform_real_distribution<double> uyaw(-M_PI, M_PI);
    bool found = false;
    for (int tries = 0; tries < 2000 && !found; ++tries) {
      x = ux(reset_rng_);
      y = uy(reset_rng_);
      yaw = uyaw(reset_rng_);
      found = freePose(x, y) && world_.typeAt(x, y).mobility != Mobility::Low;
    }
    if (!found) {
      *message = "reset: no free pose found in 2000 tries";
      return false;
    }
  } else if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(yaw) || !freePose(x, y)) {
    *message = "reset: pose is outside the world, on an obstacle or too steep";
    return false;
  }
  vehicle_->reset(x, y, yaw);
  imu_velocity_start_.setZero();
  gyro_sum_.setZero();
  gyro_count_ = 0;
  speed_integral_ = 0.0;
  *message = "vehicle reset";
  return true;
}

Eigen::Isometry3d Simulator::baseToImu() const {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  const ImuConfig& c = config_.sensors.imu;
  t.translation() = Eigen::Vector3d(c.mount_x, c.mount_y, c.mount_z);
  return t;
}

VehicleStateSample Simulator::vehicleState() const {
  const RaycastVehicle& v = *vehicle_;
  VehicleStateSample s;
  s.motor_torque = v.motorTorque();
  s.motor_current = v.motorCurrent();
  s.battery_voltage = v.batteryVoltage();
  s.motor_speed = v.motorSpeed();
  s.accelerator = v.input().accelerator;
  s.direction = v.input().direction;
  s.brake = v.input().brake;
  s.steering = v.steeringAngle();
  s.speed = v.forwardSpeed();
  for (int i = 0; i < 4; ++i) {
    const WheelState& w = v.wheels()[i];
    s.wheel_rpm[i] = w.omega * 60.0 / (2.0 * M_PI);
    s.travel[i] = w.travel;
    s.slip[i] = w.slip;
    s.sinkage[i] = w.sinkage;
    s.contact[i] = w.contact;
  }
  return s;
}

GpsFix Simulator::gpsFix() { return gps_.fix(vehicle_->pose().translation()); }

Eigen::Isometry3d Simulator::cameraPose() const {
  return vehicle_->pose() * camera_.baseToCameraLink() * CameraModel::linkToOptical();
}

}  // namespace ssma_sim
