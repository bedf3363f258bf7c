// Bullet dynamics world holding the terrain heightfield and the static obstacles.
#pragma once

#include <BulletCollision/CollisionShapes/btHeightfieldTerrainShape.h>
#include <btBulletDynamicsCommon.h>

#include <memory>
#include <vector>

#include "ssma_sim/world.h"

namespace ssma_sim {

/// Collision groups: rays of the wheels hit the ground and obstacles, not the chassis.
enum CollisionGroup : int { kGroupGround = 1, kGroupObstacle = 2, kGroupChassis = 4, kGroupWall = 8 };

/// Owns the Bullet world built from a World: heightfield, tree trunks, rocks and border walls.
class PhysicsWorld {
 public:
  explicit PhysicsWorld(const World& world);
  ~PhysicsWorld();
  PhysicsWorld(const PhysicsWorld&) = delete;
  PhysicsWorld& operator=(const PhysicsWorld&) = delete;

  btDiscreteDynamicsWorld* dynamics() { return dynamics_.get(); }
  const World& world() const { return world_; }
  /// One fixed physics step of `dt` s.
  void step(double dt);

  /// First hit of the segment from -> to against ground and obstacles.
  struct RayHit {
    bool hit = false;
    btVector3 point;
    btVector3 normal;
    double fraction = 1.0;
    bool obstacle = false;  //!< hit a tree or a rock, not the ground
  };
  RayHit rayCast(const btVector3& from, const btVector3& to) const;

 private:
  const World& world_;
  std::unique_ptr<btDefaultCollisionConfiguration> collision_config_;
  std::unique_ptr<btCollisionDispatcher> dispatcher_;
  std::unique_ptr<btBroadphaseInterface> broadphase_;
  std::unique_ptr<btSequentialImpulseConstraintSolver> solver_;
  std::unique_ptr<btDiscreteDynamicsWorld> dynamics_;
  std::unique_ptr<btHeightfieldTerrainShape> ground_shape_;
  std::vector<std::unique_ptr<btCollisionShape>> shapes_;
  std::vector<std::unique_ptr<btCollisionObject>> objects_;
};

}  // namespace ssma_sim
