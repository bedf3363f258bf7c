#include "ssma_sim/physics_world.h"

#include <algorithm>

namespace ssma_sim {

PhysicsWorld::PhysicsWorld(const World& world) : world_(world) {
  collision_config_ = std::make_unique<btDefaultCollisionConfiguration>();
  dispatcher_ = std::make_unique<btCollisionDispatcher>(collision_config_.get());
  broadphase_ = std::make_unique<btDbvtBroadphase>();
  solver_ = std::make_unique<btSequentialImpulseConstraintSolver>();
  dynamics_ = std::make_unique<btDiscreteDynamicsWorld>(dispatcher_.get(), broadphase_.get(), solver_.get(),
                                                        collision_config_.get());
  dynamics_->setGravity(btVector3(0, 0, -9.81));

  const auto [lo, hi] = std::minmax_element(world.heights.begin(), world.heights.end());
  const double min_h = *lo, max_h = std::max(*hi, *lo + 0.01f);
  ground_shape_ = std::make_unique<btHeightfieldTerrainShape>(world.nx, world.ny, world.heights.data(), min_h, max_h,
                                                              2, false);
  ground_shape_->setLocalScaling(btVector3(world.resolution, world.resolution, 1.0));
  // Bullet centres the heightfield's bounding box on the object's origin.
  auto ground = std::make_unique<btCollisionObject>();
  ground->setCollisionShape(ground_shape_.get());
  btTransform t;
  t.setIdentity();
  t.setOrigin(btVector3(0.5 * (world.minX() + world.maxX()), 0.5 * (world.minY() + world.maxY()),
                        0.5 * (min_h + max_h)));
  ground->setWorldTransform(t);
  ground->setFriction(0.8);
  dynamics_->addCollisionObject(ground.get(), kGroupGround, kGroupChassis);
  objects_.push_back(std::move(ground));

  // Walls along the border keep the vehicle on the world (it would fall off its edge).
  const double wall_h = max_h - min_h + 20.0;
  for (int side = 0; side < 4; ++side) {
    const bool along_x = side < 2;
    const double len = along_x ? world.maxX() - world.minX() : world.maxY() - world.minY();
    auto shape = std::make_unique<btBoxShape>(along_x ? btVector3(0.5 * len + 1.0, 0.5, 0.5 * wall_h)
                                                      : btVector3(0.5, 0.5 * len + 1.0, 0.5 * wall_h));
    btTransform pose;
    pose.setIdentity();
    const double cx = 0.5 * (world.minX() + world.maxX()), cy = 0.5 * (world.minY() + world.maxY());
    const double z = 0.5 * (min_h + max_h);
    if (side == 0) pose.setOrigin(btVector3(cx, world.minY() - 0.5, z));
    if (side == 1) pose.setOrigin(btVector3(cx, world.maxY() + 0.5, z));
    if (side == 2) pose.setOrigin(btVector3(world.minX() - 0.5, cy, z));
    if (side == 3) pose.setOrigin(btVector3(world.maxX() + 0.5, cy, z));
    auto obj = std::make_unique<btCollisionObject>();
    obj->setCollisionShape(shape.get());
    obj->setWorldTransform(pose);
    dynamics_->addCollisionObject(obj.get(), kGroupWall, kGroupChassis);
    shapes_.push_back(std::move(shape));
    objects_.push_back(std::move(obj));
  }

  for (const Obstacle& o : world.obstacles) {
    std::unique_ptr<btCollisionShape> shape;
    btTransform pose;
    pose.setIdentity();
    if (o.kind == Obstacle::Tree) {
      const double h = o.height;
      shape = std::make_unique<btCylinderShapeZ>(btVector3(o.radius, o.radius, 0.5 * h));
      pose.setOrigin(btVector3(o.position.x(), o.position.y(), o.position.z() + 0.5 * h - 0.3));
    } else {
      // A rock is a sphere of its radius, sunk so that `height` of it stands out.
      shape = std::make_unique<btSphereShape>(o.radius);
      pose.setOrigin(btVector3(o.position.x(), o.position.y(), o.position.z() + o.height - o.radius));
    }
    auto obj = std::make_unique<btCollisionObject>();
    obj->setCollisionShape(shape.get());
    obj->setWorldTransform(pose);
    obj->setFriction(0.7);
    dynamics_->addCollisionObject(obj.get(), kGroupObstacle, kGroupChassis);
    shapes_.push_back(std::move(shape));
    objects_.push_back(std::move(obj));
  }
}

PhysicsWorld::~PhysicsWorld() {
  for (auto& o : objects_) dynamics_->removeCollisionObject(o.get());
}

void PhysicsWorld::step(double dt) { dynamics_->stepSimulation(dt, 0, dt); }

PhysicsWorld::RayHit PhysicsWorld::rayCast(const btVector3& from, const btVector3& to) const {
  btCollisionWorld::ClosestRayResultCallback cb(from, to);
  cb.m_collisionFilterGroup = kGroupChassis;
  cb.m_collisionFilterMask = kGroupGround | kGroupObstacle;
  dynamics_->rayTest(from, to, cb);
  RayHit hit;
  if (!cb.hasHit()) return hit;
  hit.hit = true;
  hit.point = cb.m_hitPointWorld;
  hit.normal = cb.m_hitNormalWorld.normalized();
  hit.fraction = cb.m_closestHitFraction;
  hit.obstacle = cb.m_collisionObject != objects_.front().get();
  return hit;
}

}  // namespace ssma_sim
