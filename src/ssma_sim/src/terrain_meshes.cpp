// GPU buffers and obstacle meshes of the TerrainRenderer: the unit tree and rock, drawn
// instanced. See terrain_renderer_impl.h.
#include "terrain_renderer_impl.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <utility>
#include <vector>

namespace ssma_sim {
namespace terrain_internal {

GLuint makeBuffer(GLenum target, size_t bytes, const void* data, GLenum usage) {
  GLuint b = 0;
  glGenBuffers(1, &b);
  glBindBuffer(target, b);
  glBufferData(target, bytes, data, usage);
  return b;
}

void attribute(GLuint index, int size, GLsizei stride, size_t offset, GLuint divisor) {
  glEnableVertexAttribArray(index);
  glVertexAttribPointer(index, size, GL_FLOAT, GL_FALSE, stride, reinterpret_cast<const void*>(offset));
  glVertexAttribDivisor(index, divisor);
}

void buildTree(std::vector<ObjVertex>* v, std::vector<uint32_t>* idx) {
  constexpr int kSeg = 8;
  auto add = [&](float x, float y, float z, float nx, float ny, float nz, float part) {
    v->push_back({{x, y, z}, {nx, ny, nz}, part});
    return static_cast<uint32_t>(v->size() - 1);
  };
  for (int i = 0; i < kSeg; ++i) {
    const float a0 = 2.0f * M_PI * i / kSeg, a1 = 2.0f * M_PI * (i + 1) / kSeg;
    uint32_t b0 = add(std::cos(a0), std::sin(a0), -0.1f, std::cos(a0), std::sin(a0), 0, 0);
    uint32_t b1 = add(std::cos(a1), std::sin(a1), -0.1f, std::cos(a1), std::sin(a1), 0, 0);
    uint32_t t0 = add(std::cos(a0), std::sin(a0), 0.45f, std::cos(a0), std::sin(a0), 0, 0);
    uint32_t t1 = add(std::cos(a1), std::sin(a1), 0.45f, std::cos(a1), std::sin(a1), 0, 0);
    idx->insert(idx->end(), {b0, b1, t1, b0, t1, t0});
  }
  const float tiers[3][3] = {{1.0f, 0.35f, 0.75f}, {0.78f, 0.55f, 0.9f}, {0.52f, 0.72f, 1.0f}};
  constexpr int kCone = 10;
  for (const auto& t : tiers) {
    const float r = t[0], z0 = t[1], z1 = t[2];
    // Side normal of a cone in the unit mesh's coordinates (the vertex shader applies
    // the inverse scale): perpendicular to the slant.
    const float len = std::hypot(z1 - z0, r);
    const float nr = (z1 - z0) / len, nz = r / len;
    for (int i = 0; i < kCone; ++i) {
      const float a0 = 2.0f * M_PI * i / kCone, a1 = 2.0f * M_PI * (i + 1) / kCone;
      const float am = 0.5f * (a0 + a1);
      uint32_t b0 = add(r * std::cos(a0), r * std::sin(a0), z0, nr * std::cos(a0), nr * std::sin(a0), nz, 1);
      uint32_t b1 = add(r * std::cos(a1), r * std::sin(a1), z0, nr * std::cos(a1), nr * std::sin(a1), nz, 1);
      uint32_t apex = add(0, 0, z1, nr * std::cos(am), nr * std::sin(am), nz, 1);
      uint32_t c = add(0, 0, z0, 0, 0, -1, 1);
      uint32_t d0 = add(r * std::cos(a0), r * std::sin(a0), z0, 0, 0, -1, 1);
      uint32_t d1 = add(r * std::cos(a1), r * std::sin(a1), z0, 0, 0, -1, 1);
      idx->insert(idx->end(), {b0, b1, apex, c, d1, d0});
    }
  }
}

void buildRock(std::vector<ObjVertex>* v, std::vector<uint32_t>* idx) {
  const float t = (1.0f + std::sqrt(5.0f)) / 2.0f;
  std::vector<Eigen::Vector3f> p = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0},
                                    {0, -1, t}, {0, 1, t}, {0, -1, -t}, {0, 1, -t},
                                    {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  for (auto& q : p) q.normalize();
  std::vector<uint32_t> f = {0, 11, 5, 0, 5, 1, 0, 1, 7, 0, 7, 10, 0, 10, 11, 1, 5, 9, 5, 11, 4,
                             11, 10, 2, 10, 7, 6, 7, 1, 8, 3, 9, 4, 3, 4, 2, 3, 2, 6, 3, 6, 8,
                             3, 8, 9, 4, 9, 5, 2, 4, 11, 6, 2, 10, 8, 6, 7, 9, 8, 1};
  for (int level = 0; level < 2; ++level) {
    std::map<std::pair<uint32_t, uint32_t>, uint32_t> mid;
    auto midpoint = [&](uint32_t a, uint32_t b) {
      auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      p.push_back((p[a] + p[b]).normalized());
      return mid[key] = static_cast<uint32_t>(p.size() - 1);
    };
    std::vector<uint32_t> g;
    for (size_t i = 0; i < f.size(); i += 3) {
      uint32_t a = f[i], b = f[i + 1], c = f[i + 2];
      uint32_t ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
      g.insert(g.end(), {a, ab, ca, b, bc, ab, c, ca, bc, ab, bc, ca});
    }
    f.swap(g);
  }
  for (const auto& q : p) v->push_back({{q.x(), q.y(), q.z()}, {q.x(), q.y(), q.z()}, 2.0f});
  *idx = f;
}

}  // namespace terrain_internal

using terrain_internal::attribute;
using terrain_internal::buildRock;
using terrain_internal::buildTree;
using terrain_internal::makeBuffer;
using terrain_internal::ObjVertex;

void TerrainRenderer::Impl::buildObjects(const World& w) {
  for (int kind = 0; kind < 2; ++kind) {
    std::vector<ObjVertex> v;
    std::vector<uint32_t> idx;
    if (kind == 0) buildTree(&v, &idx); else buildRock(&v, &idx);
    obj_index_count[kind] = static_cast<GLsizei>(idx.size());
    glGenVertexArrays(1, &obj_vao[kind]);
    glBindVertexArray(obj_vao[kind]);
    obj_vbo[kind] = makeBuffer(GL_ARRAY_BUFFER, v.size() * sizeof(ObjVertex), v.data(), GL_STATIC_DRAW);
    obj_ibo[kind] = makeBuffer(GL_ELEMENT_ARRAY_BUFFER, idx.size() * sizeof(uint32_t), idx.data(), GL_STATIC_DRAW);
    attribute(0, 3, sizeof(ObjVertex), 0);
    attribute(1, 3, sizeof(ObjVertex), 12);
    attribute(2, 1, sizeof(ObjVertex), 24);
    inst_vbo[kind] = makeBuffer(GL_ARRAY_BUFFER, (w.obstacles.size() + 1) * 8 * sizeof(float), nullptr,
                                GL_DYNAMIC_DRAW);
    attribute(3, 4, 8 * sizeof(float), 0, 1);
    attribute(4, 4, 8 * sizeof(float), 4 * sizeof(float), 1);
  }
  glBindVertexArray(0);
  glGenVertexArrays(1, &sky_vao);  // attribute-less full-screen passes
  uint32_t seed = 0x9e3779b9u;
  for (const Obstacle& o : w.obstacles) {
    // Yaw and shade from a hash of the obstacle's index, so they never change.
    seed = seed * 1664525u + 1013904223u;
    const float yaw = (seed >> 8) * (6.2831853f / 16777216.0f);
    const float shade = ((seed * 2654435761u) >> 8) * (1.0f / 16777216.0f);
    const int kind = o.kind == Obstacle::Rock ? 1 : 0;
    instances[kind].push_back({float(o.position.x()), float(o.position.y()), float(o.position.z()), yaw,
                               float(o.radius), float(o.height), float(o.crown_radius), shade});
    const double r = kind == 0 ? std::max(o.crown_radius, o.radius) : o.radius * 1.35;
    bounds[kind].emplace_back(o.position.x(), o.position.y(), o.position.z() + 0.45 * o.height,
                              std::hypot(r, 0.55 * o.height));
  }
}

}  // namespace ssma_sim
