#include "ssma_sim/raycast_vehicle.h"

#include <algorithm>
#include <cmath>

namespace ssma_sim {

namespace {

constexpr double kGravity = 9.81;
constexpr double kSlipSpeedFloor = 0.3;    // m/s: below it slip is measured against this speed
constexpr double kRollingSpeedScale = 0.03;  // m/s over which rolling resistance builds up
constexpr double kRockFriction = 0.7;
constexpr double kBaseRolling = 0.015;     // rolling resistance on firm deformable ground

Eigen::Vector3d toEigen(const btVector3& v) { return {v.x(), v.y(), v.z()}; }
btVector3 toBullet(const Eigen::Vector3d& v) {
  return {static_cast<btScalar>(v.x()), static_cast<btScalar>(v.y()), static_cast<btScalar>(v.z())};
}

int sign(double v) { return (v > 0) - (v < 0); }

}  // namespace

RaycastVehicle::RaycastVehicle(const VehicleConfig& config, PhysicsWorld* physics)
    : config_(config), physics_(physics) {
  const VehicleConfig& c = config_;
  static_travel_ = c.mass * kGravity / (4.0 * c.suspension_stiffness);
  box_ = std::make_unique<btBoxShape>(btVector3(0.5 * c.length, 0.5 * c.width, 0.5 * c.body_height));
  shape_ = std::make_unique<btCompoundShape>();
  btTransform box_pose;
  box_pose.setIdentity();
  // base_link is at axle height; the belly is ground_clearance above the ground.
  box_pose.setOrigin(btVector3(0, 0, c.ground_clearance - c.wheel_radius + 0.5 * c.body_height));
  shape_->addChildShape(box_pose, box_.get());
  btVector3 inertia;
  box_->calculateLocalInertia(c.mass, inertia);
  btTransform start;
  start.setIdentity();
  motion_ = std::make_unique<btDefaultMotionState>(start);
  btRigidBody::btRigidBodyConstructionInfo info(c.mass, motion_.get(), shape_.get(), inertia);
  info.m_friction = 0.6;
  info.m_linearDamping = 0.0;
  info.m_angularDamping = 0.05;
  body_ = std::make_unique<btRigidBody>(info);
  body_->setActivationState(DISABLE_DEACTIVATION);
  physics_->dynamics()->addRigidBody(body_.get(), kGroupChassis, kGroupGround | kGroupObstacle | kGroupWall);
  reset(0.0, 0.0, 0.0);
}

RaycastVehicle::~RaycastVehicle() { physics_->dynamics()->removeRigidBody(body_.get()); }

Eigen::Vector3d RaycastVehicle::hardpoint(int i) const {
  const double x = (i < 2 ? 0.5 : -0.5) * config_.wheelbase;
  const double y = (i % 2 == 0 ? 0.5 : -0.5) * config_.track;
  // At rest the wheel centre sits at base_link height, (travel - static) below the hardpoint.
  return {x, y, config_.suspension_travel - static_travel_};
}

void RaycastVehicle::reset(double x, double y, double yaw) {
  const World& w = physics_->world();
  const Eigen::Vector3d n = w.normal(x, y);
  const Eigen::Quaterniond q =
      Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), n) * Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ());
  const Eigen::Vector3d p(x, y, w.height(x, y) + config_.baseHeight() / std::max(0.5, n.z()) + 0.01);
  btTransform t;
  t.setOrigin(toBullet(p));
  t.setRotation(btQuaternion(q.x(), q.y(), q.z(), q.w()));
  body_->setWorldTransform(t);
  body_->setCenterOfMassTransform(t);
  motion_->setWorldTransform(t);
  body_->setLinearVelocity(btVector3(0, 0, 0));
  body_->setAngularVelocity(btVector3(0, 0, 0));
  body_->clearForces();
  for (int i = 0; i < 4; ++i) {
    wheels_[i] = WheelState{};
    prev_travel_[i] = static_travel_;
  }
  steering_ = 0.0;
  motor_torque_ = motor_speed_ = motor_current_ = 0.0;
  battery_voltage_ = config_.battery_voltage;
}

Eigen::Isometry3d RaycastVehicle::pose() const {
  const btTransform& t = body_->getWorldTransform();
  const btQuaternion q = t.getRotation();
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).toRotationMatrix();
  out.translation() = toEigen(t.getOrigin());
  return out;
}

Eigen::Vector3d RaycastVehicle::linearVelocity() const { return toEigen(body_->getLinearVelocity()); }
Eigen::Vector3d RaycastVehicle::angularVelocity() const { return toEigen(body_->getAngularVelocity()); }
double RaycastVehicle::forwardSpeed() const { return pose().linear().col(0).dot(linearVelocity()); }

double RaycastVehicle::availableMotorTorque(double motor_speed) const {
  const double s = std::abs(motor_speed);
  if (s <= config_.motor_base_speed) return config_.motor_max_torque;
  if (s >= config_.motor_max_speed) return 0.0;
  // Constant power above the base speed, fading to zero at the maximum speed.
  const double power_limited = config_.motor_max_torque * config_.motor_base_speed / s;
  const double fade = std::min(1.0, (config_.motor_max_speed - s) / (0.1 * config_.motor_max_speed));
  return power_limited * fade;
}

void RaycastVehicle::updateSinkage(WheelState& w, const Patch& p, double vx, double dt) const {
  if (p.sinkage <= 0.0) {
    w.sinkage = std::max(0.0, w.sinkage - (0.1 + 2.0 * std::abs(vx)) * dt);
    return;
  }
  // A rolling wheel settles into a rut of about 40 % of the patch's depth; a spinning
  // wheel digs itself in further; rolling with little slip climbs back out.
  const double rim_speed = std::abs(w.omega) * config_.wheel_radius;
  const double settle = 0.4 * p.sinkage;
  double rate = 0.0;
  if (w.sinkage < settle) rate += (settle - w.sinkage) * (1.0 + 4.0 * std::abs(vx));
  rate += 0.03 * std::max(0.0, std::abs(w.slip) - 0.15) * rim_speed;
  if (std::abs(w.slip) < 0.15 && w.sinkage > settle) rate -= 0.6 * (w.sinkage - settle) * std::abs(vx);
  w.sinkage = std::clamp(w.sinkage + rate * dt, 0.0, p.sinkage);
}

void RaycastVehicle::applyForces(double dt) {
  const VehicleConfig& c = config_;
  const World& world = physics_->world();
  const btTransform& bt = body_->getWorldTransform();
  const Eigen::Isometry3d T = pose();
  const Eigen::Matrix3d R = T.linear();
  const Eigen::Vector3d com = T.translation();
  const Eigen::Vector3d v = linearVelocity();
  const Eigen::Vector3d omega_body = angularVelocity();
  const Eigen::Vector3d down = -R.col(2);
  (void)bt;

  // Steering actuator, rate-limited, then Ackermann angles of the front wheels.
  const double target = std::clamp(input_.steering, -c.max_steering_angle, c.max_steering_angle);
  steering_ += std::clamp(target - steering_, -c.steering_rate * dt, c.steering_rate * dt);
  double steer_l = steering_, steer_r = steering_;
  if (std::abs(steering_) > 1e-4) {
    const double cot = 1.0 / std::tan(steering_);
    steer_l = std::atan(1.0 / (cot - 0.5 * c.track / c.wheelbase));
    steer_r = std::atan(1.0 / (cot + 0.5 * c.track / c.wheelbase));
  }

  // Motor: one motor, equal torque to the four wheels through the gears.
  double mean_omega = 0.0;
  for (const WheelState& w : wheels_) mean_omega += 0.25 * w.omega;
  motor_speed_ = c.gear_ratio * mean_omega;
  const double accel = std::clamp(input_.accelerator, 0.0, 1.0);
  const int dir = std::clamp(input_.direction, -1, 1);
  double avail = availableMotorTorque(motor_speed_);
  if (sign(motor_speed_) == -dir) avail = c.motor_max_torque;  // turning against its direction
  motor_torque_ = dir * accel * avail;
  const double wheel_drive = motor_torque_ * c.gear_ratio * c.driveline_efficiency / 4.0;
  motor_current_ = std::abs(motor_torque_) / c.motor_torque_constant + (accel > 0 ? c.motor_no_load_current : 0.0);
  battery_voltage_ = c.battery_voltage - motor_current_ * c.battery_resistance;
  const double brake_torque = std::clamp(input_.brake, 0.0, 1.0) * c.brake_max_torque;
  const double ray_len = c.suspension_travel + c.wheel_radius + 0.2;
  const double r = c.wheel_radius, I = c.wheel_inertia;
  const double omega_limit = 1.05 * c.motor_max_speed / c.gear_ratio;

  for (int i = 0; i < 4; ++i) {
    WheelState& w = wheels_[i];
    w.steer = i == 0 ? steer_l : (i == 1 ? steer_r : 0.0);
    const Eigen::Vector3d hp = T * hardpoint(i);
    const auto hit = physics_->rayCast(toBullet(hp), toBullet(hp + down * ray_len));
    double suspension = c.suspension_travel + 1.0;  // wheel centre below the hardpoint
    const Patch* patch = nullptr;
    Eigen::Vector3d ground_n = Eigen::Vector3d::UnitZ();
    if (hit.hit) {
      const Eigen::Vector3d p = toEigen(hit.point);
      ground_n = toEigen(hit.normal);
      double dz = 0.0;
      if (!hit.obstacle && world.inside(p.x(), p.y())) {
        patch = &world.patchAt(p.x(), p.y());
        w.patch = static_cast<int>(&world.patchAt(p.x(), p.y()) - world.patches.data());
        // The tyre bridges bumps shorter than its contact patch: finer roughness is attenuated.
        const double envelope = std::min(1.0, patch->granularity / c.tire_contact_length);
        dz = envelope * world.roughness(p.x(), p.y()) - w.sinkage;
      }
      suspension = hit.fraction * ray_len - dz / std::max(0.3, -down.dot(Eigen::Vector3d::UnitZ())) - r;
    }
    if (suspension > c.suspension_travel) {
      // Wheel in the air: it spins up under the motor and stops under the brake.
      w.contact = false;
      w.travel = 0.0;
      w.normal_force = 0.0;
      w.slip = 0.0;
      double om = w.omega + dt / I * wheel_drive;
      if (brake_torque > 0) {
        const double b = brake_torque * dt / I;
        om = std::abs(om) <= b ? 0.0 : om - sign(om) * b;
      }
      w.omega = std::clamp(om, -omega_limit, omega_limit);
      prev_travel_[i] = 0.0;
      continue;
    }
    w.contact = true;
    double compression = c.suspension_travel - suspension;
    double bump = 0.0;
    if (compression > c.suspension_travel) {
      bump = compression - c.suspension_travel;
      compression = c.suspension_travel;
    }
    const double rate = (compression - prev_travel_[i]) / dt;
    prev_travel_[i] = compression;
    w.travel = compression;
    const double spring = std::max(0.0, c.suspension_stiffness * compression + c.suspension_damping * rate +
                                            20.0 * c.suspension_stiffness * bump);
    w.normal_force = spring;
    body_->applyForce(toBullet(-down * spring), toBullet(hp - com));

    // Tyre: slip ratio and slip angle in the ground plane, saturated at mu N.
    const Eigen::Vector3d pc = hp + down * (suspension + r);
    w.contact_point = pc;
    const Eigen::Vector3d heading = R * Eigen::Vector3d(std::cos(w.steer), std::sin(w.steer), 0.0);
    const Eigen::Vector3d fwd = (heading - heading.dot(ground_n) * ground_n).normalized();
    const Eigen::Vector3d lat = ground_n.cross(fwd);
    const Eigen::Vector3d vc = v + omega_body.cross(pc - com);
    const double vx = vc.dot(fwd), vy = vc.dot(lat);
    const double mu = patch ? patch->friction : kRockFriction;
    const double fmax = mu * spring;
    double fy = -c.tire_lateral_stiffness * fmax * std::atan2(vy, std::max(std::abs(vx), kSlipSpeedFloor));
    fy = std::clamp(fy, -fmax, fmax);
    const double fx_lim = std::sqrt(std::max(0.0, fmax * fmax - fy * fy));

    // Wheel spin, implicit in the tyre's longitudinal stiffness so stiff tyres stay stable.
    const double ref = std::max({std::abs(w.omega) * r, std::abs(vx), kSlipSpeedFloor});
    const double k = c.tire_longitudinal_stiffness * fmax / ref;
    double om = (w.omega + dt / I * (wheel_drive + k * r * vx)) / (1.0 + dt * k * r * r / I);
    double fx = k * (om * r - vx);
    if (std::abs(fx) > fx_lim) {
      fx = sign(fx) * fx_lim;
      om = w.omega + dt / I * (wheel_drive - fx * r);
    }
    if (brake_torque > 0) {
      const double b = brake_torque * dt / I;
      if (std::abs(om) <= b) {
        // Locked by the brake: the tyre drags at the ground speed.
        om = 0.0;
        const double k_lock = c.tire_longitudinal_stiffness * fmax / std::max(std::abs(vx), kSlipSpeedFloor);
        fx = std::clamp(-k_lock * vx, -fx_lim, fx_lim);
      } else {
        om -= sign(om) * b;
        fx = std::clamp(k * (om * r - vx), -fx_lim, fx_lim);
      }
    }
    w.omega = std::clamp(om, -omega_limit, omega_limit);
    const double rim = w.omega * r;
    const double denom = std::max({std::abs(rim), std::abs(vx), 0.05});
    w.slip = std::clamp((rim - vx) / denom, -1.0, 1.0);

    // Rolling resistance: bulldozing a rut on deformable ground, hysteresis on firm ground.
    double crr = kBaseRolling;
    if (patch) {
      crr = patch->sinkage > 0.0
                ? kBaseRolling + patch->rolling_resistance * (0.3 + 0.7 * w.sinkage / patch->sinkage)
                : patch->rolling_resistance;
      updateSinkage(w, *patch, vx, dt);
    } else {
      w.sinkage = 0.0;
    }
    const double froll = -crr * spring * std::tanh(vx / kRollingSpeedScale);
    body_->applyForce(toBullet(fwd * (fx + froll) + lat * fy), toBullet(pc - com));
  }
}

}  // namespace ssma_sim
