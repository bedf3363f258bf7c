// Terrain meshes of the TerrainRenderer: chunks of the heightfield with four levels of
// detail (each with its worst height error) and skirts, the terrain-type texture and the
// tyre-mark mask. See terrain_renderer_impl.h.
#include "terrain_renderer_impl.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

namespace ssma_sim {

using terrain_internal::attribute;
using terrain_internal::Chunk;
using terrain_internal::kChunkCells;
using terrain_internal::kLods;
using terrain_internal::kMaxTypes;
using terrain_internal::kTireRes;
using terrain_internal::makeBuffer;
using terrain_internal::makeTexture;
using terrain_internal::Vertex;

void TerrainRenderer::Impl::buildTerrain(const World& w) {
  const int nx = w.nx, ny = w.ny;
  const float res = static_cast<float>(w.resolution);
  auto h = [&](int ix, int iy) { return w.heights[size_t(iy) * nx + ix]; };
  // Per-sample normals from central differences of the full-resolution grid; coarse
  // LODs reuse them, so shading does not pop when a tile changes LOD.
  std::vector<Eigen::Vector3f> normals(size_t(nx) * ny);
  for (int iy = 0; iy < ny; ++iy) {
    for (int ix = 0; ix < nx; ++ix) {
      const int x0 = std::max(ix - 1, 0), x1 = std::min(ix + 1, nx - 1);
      const int y0 = std::max(iy - 1, 0), y1 = std::min(iy + 1, ny - 1);
      const float dzdx = (h(x1, iy) - h(x0, iy)) / ((x1 - x0) * res);
      const float dzdy = (h(ix, y1) - h(ix, y0)) / ((y1 - y0) * res);
      normals[size_t(iy) * nx + ix] = Eigen::Vector3f(-dzdx, -dzdy, 1.0f).normalized();
    }
  }
  const int n_types = std::clamp(int(w.types.size()), 1, kMaxTypes);
  for (int t = 0; t < kMaxTypes; ++t) {
    TerrainLook look = t < int(w.types.size()) ? w.types[t].look : TerrainLook();
    look.pattern = std::clamp(look.pattern, 0, 5);
    look.pattern_scale = std::max(look.pattern_scale, 1e-3);
    if (t < n_types) looks.push_back(look);
    deformable.push_back(t < int(w.types.size()) && w.types[t].deformable() ? 1.0f : 0.0f);
  }
  // Terrain type index per sample, read with texelFetch (never filtered).
  std::vector<uint8_t> type_of(size_t(nx) * ny, 0);
  for (size_t i = 0; i < type_of.size() && i < w.patch_of.size(); ++i) {
    if (w.patch_of[i] < w.patches.size()) {
      type_of[i] = static_cast<uint8_t>(std::clamp(w.patches[w.patch_of[i]].type, 0, n_types - 1));
    }
  }
  std::vector<Vertex> verts;
  std::vector<uint32_t> idx;
  auto vertex = [&](int ix, int iy, float drop) {
    const Eigen::Vector3f& n = normals[size_t(iy) * nx + ix];
    verts.push_back({{static_cast<float>(w.origin_x + ix * w.resolution),
                      static_cast<float>(w.origin_y + iy * w.resolution), h(ix, iy) - drop},
                     {n.x(), n.y(), n.z()}});
    return static_cast<uint32_t>(verts.size() - 1);
  };
  for (int cy = 0; cy < ny - 1; cy += kChunkCells) {
    for (int cx = 0; cx < nx - 1; cx += kChunkCells) {
      const int x_end = std::min(cx + kChunkCells, nx - 1), y_end = std::min(cy + kChunkCells, ny - 1);
      Chunk chunk;
      float zmin = 1e30f, zmax = -1e30f;
      for (int iy = cy; iy <= y_end; ++iy) {
        for (int ix = cx; ix <= x_end; ++ix) {
          zmin = std::min(zmin, h(ix, iy)), zmax = std::max(zmax, h(ix, iy));
          chunk.types |= 1u << type_of[size_t(iy) * nx + ix];
        }
      }
      float skirt = 0.05f;
      for (int lod = 0; lod < kLods; ++lod) {
        // Sample positions of this LOD; the tile's last row/column is always kept so
        // neighbouring tiles share their border vertices.
        std::vector<int> xs, ys;
        for (int ix = cx; ix < x_end; ix += 1 << lod) xs.push_back(ix);
        for (int iy = cy; iy < y_end; iy += 1 << lod) ys.push_back(iy);
        xs.push_back(x_end);
        ys.push_back(y_end);
        // Worst vertical error of this LOD's triangles against the full grid (the LOD
        // is picked by its projected size: flat ground coarsens early, mounds late),
        // and the worst along the tile border: a crack between two tiles is at most
        // the sum of their border errors, so a skirt of twice that closes it.
        float err = 0.0f, border = 0.0f;
        for (size_t j = 0; j + 1 < ys.size(); ++j) {
          for (size_t i = 0; i + 1 < xs.size(); ++i) {
            const float za = h(xs[i], ys[j]), zb = h(xs[i + 1], ys[j]);
            const float zc = h(xs[i], ys[j + 1]), zd = h(xs[i + 1], ys[j + 1]);
            for (int iy = ys[j]; iy <= ys[j + 1]; ++iy) {
              for (int ix = xs[i]; ix <= xs[i + 1]; ++ix) {
                const float tx = float(ix - xs[i]) / float(xs[i + 1] - xs[i]);
                const float ty = float(iy - ys[j]) / float(ys[j + 1] - ys[j]);
                const float z = tx >= ty ? za + tx * (zb - za) + ty * (zd - zb) : za + ty * (zc - za) + tx * (zd - zc);
                const float e = std::abs(z - h(ix, iy));
                err = std::max(err, e);
                if (ix == cx || ix == x_end || iy == cy || iy == y_end) border = std::max(border, e);
              }
            }
          }
        }
        chunk.error[lod] = err;
        skirt = std::max(skirt, 2.0f * border + 0.05f);
        const uint32_t v0 = static_cast<uint32_t>(verts.size());
        for (int iy : ys) for (int ix : xs) vertex(ix, iy, 0.0f);
        chunk.first[lod] = idx.size() * sizeof(uint32_t);
        const uint32_t w_row = static_cast<uint32_t>(xs.size());
        for (uint32_t j = 0; j + 1 < ys.size(); ++j) {
          for (uint32_t i = 0; i + 1 < xs.size(); ++i) {
            const uint32_t a = v0 + j * w_row + i, b = a + 1, c = a + w_row, d = c + 1;
            idx.insert(idx.end(), {a, b, d, a, d, c});  // counter-clockwise seen from above
          }
        }
        // Skirts: each border vertex gets a copy hanging `skirt` below it; the quads
        // between them face outwards, so back-face culling drops them from inside.
        std::vector<std::pair<int, int>> ring;
        for (int ix : xs) ring.push_back({ix, cy});
        for (size_t k = 1; k < ys.size(); ++k) ring.push_back({x_end, ys[k]});
        for (int k = int(xs.size()) - 2; k >= 0; --k) ring.push_back({xs[k], y_end});
        for (int k = int(ys.size()) - 2; k >= 0; --k) ring.push_back({cx, ys[k]});
        for (size_t k = 0; k + 1 < ring.size(); ++k) {
          const uint32_t a = vertex(ring[k].first, ring[k].second, 0.0f);
          const uint32_t a2 = vertex(ring[k].first, ring[k].second, skirt);
          const uint32_t b = vertex(ring[k + 1].first, ring[k + 1].second, 0.0f);
          const uint32_t b2 = vertex(ring[k + 1].first, ring[k + 1].second, skirt);
          idx.insert(idx.end(), {a, a2, b, b, a2, b2});  // the ring runs anticlockwise
        }
        chunk.count[lod] = static_cast<GLsizei>(idx.size() - chunk.first[lod] / sizeof(uint32_t));
      }
      chunk.lo = Eigen::Vector3f(float(w.origin_x + cx * w.resolution), float(w.origin_y + cy * w.resolution),
                                 zmin - skirt);
      chunk.hi = Eigen::Vector3f(float(w.origin_x + x_end * w.resolution), float(w.origin_y + y_end * w.resolution),
                                 zmax);
      chunks.push_back(chunk);
    }
  }
  glGenVertexArrays(1, &terrain_vao);
  glBindVertexArray(terrain_vao);
  terrain_vbo = makeBuffer(GL_ARRAY_BUFFER, verts.size() * sizeof(Vertex), verts.data(), GL_STATIC_DRAW);
  terrain_ibo = makeBuffer(GL_ELEMENT_ARRAY_BUFFER, idx.size() * sizeof(uint32_t), idx.data(), GL_STATIC_DRAW);
  attribute(0, 3, sizeof(Vertex), 0);
  attribute(1, 3, sizeof(Vertex), 12);
  glBindVertexArray(0);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  type_tex = makeTexture(GL_R8UI, nx, ny, GL_RED_INTEGER, GL_UNSIGNED_BYTE, type_of.data(), GL_NEAREST);
  // Tyre-mark mask over the whole world, linearly filtered for soft track edges.
  tire_ox = w.origin_x, tire_oy = w.origin_y;
  tire_w = static_cast<int>(std::ceil((nx - 1) * w.resolution / kTireRes)) + 1;
  tire_h = static_cast<int>(std::ceil((ny - 1) * w.resolution / kTireRes)) + 1;
  tire.assign(size_t(tire_w) * tire_h, 0);
  tire_tex = makeTexture(GL_R8, tire_w, tire_h, GL_RED, GL_UNSIGNED_BYTE, tire.data(), GL_LINEAR);
}

}  // namespace ssma_sim
