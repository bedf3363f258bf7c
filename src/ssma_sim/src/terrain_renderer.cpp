// Headless OpenGL renderer of a World through EGL. See terrain_renderer.h.
//
// This file: construction and teardown, tyre marks and the per-frame render (culling,
// level-of-detail choice, drawing, read-back). The EGL set-up, meshes, levels of detail
// and shader programs are in the files listed in terrain_renderer_impl.h.
#include "ssma_sim/terrain_renderer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <stdexcept>
#include <string>

#include "terrain_renderer_impl.h"
#include "terrain_shaders.h"

namespace ssma_sim {

using terrain_internal::Chunk;
using terrain_internal::ContextScope;
using terrain_internal::kLodErrorPixels;
using terrain_internal::kLods;
using terrain_internal::kTireRes;
using terrain_internal::openContext;
using terrain_internal::program;
using terrain_internal::releaseDisplay;

TerrainRenderer::Impl::Impl(const World& world, const CameraModel& cam)
    : camera(cam), width(cam.config().width), height(cam.config().height) {
  if (world.nx < 2 || world.ny < 2 || world.heights.size() != size_t(world.nx) * world.ny) {
    throw std::runtime_error("TerrainRenderer: world heightfield is empty or not nx * ny");
  }
  const ContextScope scope;
  egl = openContext();  // leaves the new context current
  try {
    GLint n_ext = 0;
    glGetIntegerv(GL_NUM_EXTENSIONS, &n_ext);
    for (GLint i = 0; i < n_ext; ++i) {
      deferred |= std::strcmp(reinterpret_cast<const char*>(glGetStringi(GL_EXTENSIONS, i)),
                              "GL_ARB_shader_stencil_export") == 0;
    }
    if (const char* env = std::getenv("SSMA_RENDER_FORWARD")) deferred &= std::string(env) != "1";
    buildFramebuffers();
    buildTerrain(world);
    buildObjects(world);
    const std::string patterns = shaders::kTerrainPatterns, type = shaders::kTerrainType;
    if (deferred) {
      terrain_prog = program(shaders::kTerrainVert, type + shaders::kTerrainGbufferFrag, "terrain G-buffer",
                             "#extension GL_ARB_shader_stencil_export : require\n");
      for (const TerrainLook& look : looks) {  // only the patterns this world uses
        GLuint& p = resolve_prog[look.pattern];
        if (p == 0) {
          p = program(shaders::kSkyVert, patterns + shaders::kTerrainResolveFrag, "terrain resolve",
                      "#define PATTERN " + std::to_string(look.pattern) + "\n");
        }
      }
    } else {
      terrain_prog = program(shaders::kTerrainVert, patterns + type + shaders::kTerrainForwardFrag, "terrain");
    }
    object_prog = program(shaders::kObjectVert, shaders::kObjectFrag, "obstacle");
    sky_prog = program(shaders::kSkyVert, shaders::kSkyFrag, "sky");
    for (GLuint p : {terrain_prog, object_prog, sky_prog}) setUniforms(p, world);
    for (GLuint p : resolve_prog) if (p != 0) setUniforms(p, world);
    if (glGetError() != GL_NO_ERROR) throw std::runtime_error("TerrainRenderer: OpenGL error during set-up");
  } catch (...) {
    cleanup();  // the constructor did not finish, so the destructor will not run
    throw;
  }
}

void TerrainRenderer::Impl::cleanup() {
  if (egl.context == EGL_NO_CONTEXT) return;
  const ContextScope scope;
  if (eglMakeCurrent(egl.display, egl.surface, egl.surface, egl.context)) {
    const GLuint fbos[] = {fbo_g, fbo_c}, rbs[] = {color_rb, depth_rb};
    glDeleteFramebuffers(2, fbos);
    glDeleteRenderbuffers(2, rbs);
    for (GLuint p : {terrain_prog, object_prog, sky_prog}) glDeleteProgram(p);
    for (GLuint p : resolve_prog) glDeleteProgram(p);
    const GLuint vaos[] = {terrain_vao, obj_vao[0], obj_vao[1], sky_vao};
    glDeleteVertexArrays(4, vaos);
    const GLuint bufs[] = {terrain_vbo, terrain_ibo, obj_vbo[0], obj_vbo[1], obj_ibo[0], obj_ibo[1],
                           inst_vbo[0], inst_vbo[1]};
    glDeleteBuffers(8, bufs);
    const GLuint texs[] = {type_tex, tire_tex, gpos_tex, gnorm_tex};
    glDeleteTextures(4, texs);
    eglMakeCurrent(egl.display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  }
  if (egl.surface != EGL_NO_SURFACE) eglDestroySurface(egl.display, egl.surface);
  eglDestroyContext(egl.display, egl.context);
  egl.context = EGL_NO_CONTEXT;
  releaseDisplay(egl.display);
}

TerrainRenderer::TerrainRenderer(const World& world, const CameraModel& camera)
    : impl_(std::make_unique<Impl>(world, camera)) {}

TerrainRenderer::~TerrainRenderer() = default;

int TerrainRenderer::lastTriangleCount() const { return impl_->triangles; }

void TerrainRenderer::addTireMark(double x, double y, double radius, float strength) {
  Impl& m = *impl_;
  strength = std::clamp(strength, 0.0f, 1.0f);
  if (strength <= 0.0f || !(radius > 0.0)) return;
  // Soft-edged disc, one texel of falloff; strengths add up to a full (255) mask. Only
  // the CPU copy changes here: render() uploads the touched rectangle.
  const double cx = (x - m.tire_ox) / kTireRes, cy = (y - m.tire_oy) / kTireRes, r = radius / kTireRes;
  const int x0 = std::max(0, int(std::floor(cx - r - 1))), x1 = std::min(m.tire_w - 1, int(std::ceil(cx + r + 1)));
  const int y0 = std::max(0, int(std::floor(cy - r - 1))), y1 = std::min(m.tire_h - 1, int(std::ceil(cy + r + 1)));
  if (x0 > x1 || y0 > y1) return;
  for (int iy = y0; iy <= y1; ++iy) {
    for (int ix = x0; ix <= x1; ++ix) {
      const double cover = std::clamp(r + 0.5 - std::hypot(ix - cx, iy - cy), 0.0, 1.0);
      uint8_t& t = m.tire[size_t(iy) * m.tire_w + ix];
      t = static_cast<uint8_t>(std::min(255L, t + std::lround(255.0 * strength * cover)));
    }
  }
  m.dirty_x0 = std::min(m.dirty_x0, x0), m.dirty_x1 = std::max(m.dirty_x1, x1);
  m.dirty_y0 = std::min(m.dirty_y0, y0), m.dirty_y1 = std::max(m.dirty_y1, y1);
}

void TerrainRenderer::render(const Eigen::Isometry3d& T_map_optical, std::vector<uint8_t>* rgb) {
  Impl& m = *impl_;
  const ContextScope scope;
  scope.enter(m.egl);
  if (m.dirty_x1 >= m.dirty_x0) {  // upload only the tyre marks added since the last frame
    glBindTexture(GL_TEXTURE_2D, m.tire_tex);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, m.tire_w);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTexSubImage2D(GL_TEXTURE_2D, 0, m.dirty_x0, m.dirty_y0, m.dirty_x1 - m.dirty_x0 + 1,
                    m.dirty_y1 - m.dirty_y0 + 1, GL_RED, GL_UNSIGNED_BYTE,
                    &m.tire[size_t(m.dirty_y0) * m.tire_w + m.dirty_x0]);
    glPixelStorei(GL_UNPACK_ROW_LENGTH, 0);
    m.dirty_x0 = m.dirty_y0 = 1 << 30;
    m.dirty_x1 = m.dirty_y1 = -1;
  }
  // Projection straight from the pinhole: NDC x = 2 (u + 0.5) / W - 1 and
  // y = 1 - 2 (v + 0.5) / H for (u, v) = (fx X/Z + cx, fy Y/Z + cy), i.e. pixel centres
  // at integer (u, v) as in OpenCV/ROS, row 0 at the top after the row flip below.
  const CameraModel& cam = m.camera;
  const double W = m.width, H = m.height, n = cam.config().near_clip, f = cam.config().far_clip;
  Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
  P(0, 0) = 2.0 * cam.fx() / W;
  P(0, 2) = 2.0 * (cam.cx() + 0.5) / W - 1.0;
  P(1, 1) = -2.0 * cam.fy() / H;
  P(1, 2) = 1.0 - 2.0 * (cam.cy() + 0.5) / H;
  P(2, 2) = (f + n) / (f - n);
  P(2, 3) = -2.0 * f * n / (f - n);
  P(3, 2) = 1.0;
  const Eigen::Matrix4f VP = (P * T_map_optical.inverse().matrix()).cast<float>();
  const Eigen::Vector3f eye = T_map_optical.translation().cast<float>();
  // Frustum planes (a, b, c, d), inside where a x + b y + c z + d >= 0.
  std::array<Eigen::Vector4f, 6> planes;
  for (int i = 0; i < 3; ++i) {
    planes[2 * i] = (VP.row(3) + VP.row(i)).transpose();
    planes[2 * i + 1] = (VP.row(3) - VP.row(i)).transpose();
  }
  auto sphere_visible = [&](const Eigen::Vector3f& c, float r) {
    for (const auto& p : planes) {
      if (p.head<3>().dot(c) + p.w() < -r * p.head<3>().norm()) return false;
    }
    return true;
  };

  glBindFramebuffer(GL_FRAMEBUFFER, m.deferred ? m.fbo_g : m.fbo_c);
  const GLenum color0 = GL_COLOR_ATTACHMENT0;
  glDrawBuffers(1, &color0);
  glViewport(0, 0, m.width, m.height);
  glDisable(GL_STENCIL_TEST);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LEQUAL);
  glEnable(GL_CULL_FACE);
  glCullFace(GL_BACK);
  glFrontFace(GL_CCW);
  glClearColor(0, 0, 0, 1);
  glClearStencil(0);
  glStencilMask(0xff);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT | GL_STENCIL_BUFFER_BIT);
  m.triangles = 0;

  // Obstacles first (culled by bounding sphere and far clip): the terrain they hide then
  // fails the depth test, before shading where the shader allows early tests.
  glUseProgram(m.object_prog);
  glUniformMatrix4fv(glGetUniformLocation(m.object_prog, "uViewProj"), 1, GL_FALSE, VP.data());
  glUniform3fv(glGetUniformLocation(m.object_prog, "uCamPos"), 1, eye.data());
  for (int kind = 0; kind < 2; ++kind) {
    std::vector<std::array<float, 8>> visible;
    for (size_t i = 0; i < m.instances[kind].size(); ++i) {
      const Eigen::Vector3f c = m.bounds[kind][i].head<3>();
      const float r = m.bounds[kind][i].w();
      if ((c - eye).norm() - r <= f && sphere_visible(c, r)) visible.push_back(m.instances[kind][i]);
    }
    if (visible.empty()) continue;
    glBindVertexArray(m.obj_vao[kind]);
    glBindBuffer(GL_ARRAY_BUFFER, m.inst_vbo[kind]);
    glBufferSubData(GL_ARRAY_BUFFER, 0, visible.size() * 8 * sizeof(float), visible.data());
    glDrawElementsInstanced(GL_TRIANGLES, m.obj_index_count[kind], GL_UNSIGNED_INT, nullptr,
                            static_cast<GLsizei>(visible.size()));
    m.triangles += static_cast<int>(visible.size()) * m.obj_index_count[kind] / 3;
  }

  // Terrain tiles: frustum-cull, pick the coarsest LOD whose height error projects to
  // under kLodErrorPixels, draw near to far.
  std::vector<std::pair<float, int>> order;  // (distance, packed chunk * kLods + lod)
  for (size_t i = 0; i < m.chunks.size(); ++i) {
    const Chunk& c = m.chunks[i];
    bool inside = true;
    for (const auto& p : planes) {
      const Eigen::Vector3f corner((p.x() >= 0 ? c.hi : c.lo).x(), (p.y() >= 0 ? c.hi : c.lo).y(),
                                   (p.z() >= 0 ? c.hi : c.lo).z());
      if (p.head<3>().dot(corner) + p.w() < 0) { inside = false; break; }
    }
    if (!inside) continue;
    const float d = (eye.cwiseMax(c.lo).cwiseMin(c.hi) - eye).norm();
    if (d > f) continue;
    int lod = kLods - 1;
    while (lod > 0 && c.error[lod] * cam.fx() > kLodErrorPixels * std::max(d, 1e-3f)) --lod;
    order.push_back({d, static_cast<int>(i) * kLods + lod});
  }
  std::sort(order.begin(), order.end());
  std::vector<GLsizei> counts;
  std::vector<const void*> offsets;
  // Per type, the screen rectangle of the visible tiles it occurs in: its resolve
  // pass is scissored to that, since even a stencil-rejected pixel costs time.
  std::vector<Eigen::AlignedBox2i> type_rect(m.looks.size());
  for (const auto& o : order) {
    const Chunk& c = m.chunks[o.second / kLods];
    const int lod = o.second % kLods;
    const Eigen::AlignedBox2i screen(Eigen::Vector2i(0, 0), Eigen::Vector2i(m.width, m.height));
    Eigen::AlignedBox2i rect = screen;  // if a corner lies behind the camera
    Eigen::AlignedBox2f ndc;
    bool in_front = true;
    for (int k = 0; k < 8 && in_front; ++k) {
      const Eigen::Vector4f q = VP * Eigen::Vector4f(k & 1 ? c.hi.x() : c.lo.x(), k & 2 ? c.hi.y() : c.lo.y(),
                                                    k & 4 ? c.hi.z() : c.lo.z(), 1.0f);
      in_front = q.w() > 1e-3f;
      ndc.extend(Eigen::Vector2f(q.x() / q.w(), q.y() / q.w()));
    }
    if (in_front) {
      const Eigen::Vector2f size(W, H);
      const Eigen::Vector2f lo = (ndc.min().array() + 1.0f) * 0.5f * size.array() - 1.0f;
      const Eigen::Vector2f hi = (ndc.max().array() + 1.0f) * 0.5f * size.array() + 1.0f;
      rect = Eigen::AlignedBox2i(lo.array().floor().cast<int>(), hi.array().ceil().cast<int>());
    }
    for (size_t t = 0; t < type_rect.size(); ++t) {
      if (c.types & (1u << t)) type_rect[t].extend(rect);
    }
    counts.push_back(c.count[lod]);
    offsets.push_back(reinterpret_cast<const void*>(c.first[lod]));
    m.triangles += c.count[lod] / 3;
  }
  glUseProgram(m.terrain_prog);
  glUniformMatrix4fv(glGetUniformLocation(m.terrain_prog, "uViewProj"), 1, GL_FALSE, VP.data());
  glUniform3fv(glGetUniformLocation(m.terrain_prog, "uCamPos"), 1, eye.data());
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, m.type_tex);
  glActiveTexture(GL_TEXTURE1);
  glBindTexture(GL_TEXTURE_2D, m.tire_tex);
  glActiveTexture(GL_TEXTURE0);
  glBindVertexArray(m.terrain_vao);
  if (m.deferred) {
    const GLenum gbuf[] = {GL_NONE, GL_COLOR_ATTACHMENT1, GL_COLOR_ATTACHMENT2};
    glDrawBuffers(3, gbuf);
    glEnable(GL_STENCIL_TEST);
    glStencilFunc(GL_ALWAYS, 0, 0xff);
    glStencilOp(GL_KEEP, GL_KEEP, GL_REPLACE);  // the shader supplies the reference
  }
  if (!counts.empty()) {
    glMultiDrawElements(GL_TRIANGLES, counts.data(), GL_UNSIGNED_INT, offsets.data(),
                        static_cast<GLsizei>(counts.size()));
  }
  if (m.deferred) {
    // Switching framebuffers also makes llvmpipe finish the G-buffer before it is read.
    glBindFramebuffer(GL_FRAMEBUFFER, m.fbo_c);
    glDrawBuffers(1, &color0);
    glDisable(GL_DEPTH_TEST);
    glStencilOp(GL_KEEP, GL_KEEP, GL_KEEP);
    glActiveTexture(GL_TEXTURE2);
    glBindTexture(GL_TEXTURE_2D, m.gpos_tex);
    glActiveTexture(GL_TEXTURE3);
    glBindTexture(GL_TEXTURE_2D, m.gnorm_tex);
    glActiveTexture(GL_TEXTURE0);
    glBindVertexArray(m.sky_vao);
    glEnable(GL_SCISSOR_TEST);
    for (size_t t = 0; t < m.looks.size(); ++t) {
      const Eigen::AlignedBox2i rect =
          type_rect[t].intersection(Eigen::AlignedBox2i(Eigen::Vector2i(0, 0), Eigen::Vector2i(m.width, m.height)));
      if (rect.isEmpty() || rect.sizes().minCoeff() <= 0) continue;  // type not in view
      glScissor(rect.min().x(), rect.min().y(), rect.sizes().x(), rect.sizes().y());
      const TerrainLook& look = m.looks[t];
      const GLuint p = m.resolve_prog[look.pattern];
      glUseProgram(p);
      glUniform3fv(glGetUniformLocation(p, "uTypeBase"), 1, look.base_color.data());
      glUniform3fv(glGetUniformLocation(p, "uTypeSecond"), 1, look.secondary_color.data());
      glUniform1f(glGetUniformLocation(p, "uTypeScale"), static_cast<float>(look.pattern_scale));
      glUniform1f(glGetUniformLocation(p, "uTypeDeform"), m.deformable[t]);
      glUniform3fv(glGetUniformLocation(p, "uCamPos"), 1, eye.data());
      // Early stencil rejection: pixels of other types never run this shader.
      glStencilFunc(GL_EQUAL, static_cast<GLint>(t + 1), 0xff);
      glDrawArrays(GL_TRIANGLES, 0, 3);
      m.triangles += 1;
    }
    glDisable(GL_SCISSOR_TEST);
    glDisable(GL_STENCIL_TEST);
    glEnable(GL_DEPTH_TEST);
  }

  // Sky last, at the far plane: only uncovered pixels run its shader.
  glUseProgram(m.sky_prog);
  const Eigen::Matrix3f R = T_map_optical.linear().cast<float>();
  glUniformMatrix3fv(glGetUniformLocation(m.sky_prog, "uMapFromOptical"), 1, GL_FALSE, R.data());
  glBindVertexArray(m.sky_vao);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  m.triangles += 1;
  glBindVertexArray(0);

  m.readback.resize(size_t(m.width) * m.height * 4);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadBuffer(GL_COLOR_ATTACHMENT0);
  glReadPixels(0, 0, m.width, m.height, GL_RGBA, GL_UNSIGNED_BYTE, m.readback.data());
  const GLenum err = glGetError();
  if (err != GL_NO_ERROR) {
    std::ostringstream s;
    s << "TerrainRenderer: OpenGL error 0x" << std::hex << err << " while rendering";
    throw std::runtime_error(s.str());
  }
  // OpenGL's first row is the bottom one: flip, and drop alpha.
  rgb->resize(size_t(m.width) * m.height * 3);
  for (int y = 0; y < m.height; ++y) {
    const uint8_t* src = &m.readback[size_t(m.height - 1 - y) * m.width * 4];
    uint8_t* dst = &(*rgb)[size_t(y) * m.width * 3];
    for (int x = 0; x < m.width; ++x) {
      dst[3 * x] = src[4 * x], dst[3 * x + 1] = src[4 * x + 1], dst[3 * x + 2] = src[4 * x + 2];
    }
  }
}

}  // namespace ssma_sim
