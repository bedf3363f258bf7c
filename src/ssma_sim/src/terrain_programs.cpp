// Shader programs, framebuffers and constant uniforms of the TerrainRenderer. See
// terrain_renderer_impl.h.
#include "terrain_renderer_impl.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "terrain_shaders.h"

namespace ssma_sim {
namespace terrain_internal {

namespace {

GLuint compile(GLenum type, const std::string& src, const char* what) {
  GLuint s = glCreateShader(type);
  const char* p = src.c_str();
  glShaderSource(s, 1, &p, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[4096] = {0};
    glGetShaderInfoLog(s, sizeof(log), nullptr, log);
    glDeleteShader(s);
    throw std::runtime_error(std::string("TerrainRenderer: ") + what + " shader: " + log);
  }
  return s;
}

}  // namespace

GLuint program(const char* vert, const std::string& frag, const char* what, const std::string& preamble) {
  GLuint vs = compile(GL_VERTEX_SHADER, vert, what);
  GLuint fs = compile(GL_FRAGMENT_SHADER, "#version 330 core\n" + preamble + shaders::kCommon + frag, what);
  GLuint p = glCreateProgram();
  glAttachShader(p, vs);
  glAttachShader(p, fs);
  glLinkProgram(p);
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = 0;
  glGetProgramiv(p, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[4096] = {0};
    glGetProgramInfoLog(p, sizeof(log), nullptr, log);
    glDeleteProgram(p);
    throw std::runtime_error(std::string("TerrainRenderer: linking ") + what + ": " + log);
  }
  return p;
}

GLuint makeTexture(GLint internal, int w, int h, GLenum format, GLenum type, const void* data, GLint filter) {
  GLuint t = 0;
  glGenTextures(1, &t);
  glBindTexture(GL_TEXTURE_2D, t);
  glTexImage2D(GL_TEXTURE_2D, 0, internal, w, h, 0, format, type, data);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, filter);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  return t;
}

}  // namespace terrain_internal

using terrain_internal::kMaxTypes;
using terrain_internal::kTireRes;
using terrain_internal::makeTexture;

void TerrainRenderer::Impl::buildFramebuffers() {
  // RGBA8: the colour format every implementation must render to; read back as RGB.
  glGenRenderbuffers(1, &color_rb);
  glBindRenderbuffer(GL_RENDERBUFFER, color_rb);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
  glGenRenderbuffers(1, &depth_rb);
  glBindRenderbuffer(GL_RENDERBUFFER, depth_rb);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_DEPTH24_STENCIL8, width, height);
  // Two framebuffers sharing colour and depth-stencil: the G-buffer is written through
  // fbo_g and read while fbo_c is bound, so no texture is sampled while attached.
  for (GLuint* fbo : {&fbo_g, &fbo_c}) {
    if (fbo == &fbo_g && !deferred) continue;
    glGenFramebuffers(1, fbo);
    glBindFramebuffer(GL_FRAMEBUFFER, *fbo);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, color_rb);
    glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_STENCIL_ATTACHMENT, GL_RENDERBUFFER, depth_rb);
    if (fbo == &fbo_g) {
      // World position + footprint; normal + longer footprint axis.
      gpos_tex = makeTexture(GL_RGBA32F, width, height, GL_RGBA, GL_FLOAT, nullptr, GL_NEAREST);
      gnorm_tex = makeTexture(GL_RGBA16F, width, height, GL_RGBA, GL_FLOAT, nullptr, GL_NEAREST);
      glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT1, GL_TEXTURE_2D, gpos_tex, 0);
      glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT2, GL_TEXTURE_2D, gnorm_tex, 0);
    }
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE) {
      throw std::runtime_error("TerrainRenderer: framebuffer incomplete");
    }
  }
}

// Every program gets every constant uniform it declares (unknown names are ignored).
void TerrainRenderer::Impl::setUniforms(GLuint p, const World& w) {
  auto loc = [&](const char* name) { return glGetUniformLocation(p, name); };
  const Lighting& l = w.lighting;
  const Eigen::Vector3f sun = l.sun_direction.norm() > 1e-6f ? l.sun_direction.normalized() : Eigen::Vector3f::UnitZ();
  glUseProgram(p);
  glUniform3fv(loc("uSunDir"), 1, sun.data());
  glUniform3fv(loc("uSunColor"), 1, l.sun_color.data());
  glUniform3fv(loc("uAmbient"), 1, l.ambient.data());
  glUniform3fv(loc("uSkyZenith"), 1, l.sky_zenith.data());
  glUniform3fv(loc("uSkyHorizon"), 1, l.sky_horizon.data());
  glUniform1f(loc("uFogDist"), std::max(l.fog_distance, 1.0f));
  glUniform4f(loc("uIntrinsics"), camera.fx(), camera.fy(), camera.cx(), camera.cy());
  glUniform1f(loc("uImageHeight"), height);
  glUniform1i(loc("uTypeTex"), 0);
  glUniform1i(loc("uTireTex"), 1);
  glUniform1i(loc("uGPos"), 2);
  glUniform1i(loc("uGNormal"), 3);
  glUniform2f(loc("uGridOrigin"), w.origin_x, w.origin_y);
  glUniform1f(loc("uGridRes"), w.resolution);
  glUniform2i(loc("uGridSize"), w.nx, w.ny);
  glUniform2f(loc("uTireOrigin"), w.origin_x, w.origin_y);
  glUniform1f(loc("uTireRes"), kTireRes);
  glUniform2f(loc("uTireSize"), tire_w, tire_h);
  // Per-type looks of the forward program.
  float base[kMaxTypes * 3] = {0}, second[kMaxTypes * 3] = {0}, scale[kMaxTypes] = {0};
  GLint pattern[kMaxTypes] = {0};
  for (size_t t = 0; t < looks.size(); ++t) {
    for (int c = 0; c < 3; ++c) base[3 * t + c] = looks[t].base_color[c], second[3 * t + c] = looks[t].secondary_color[c];
    pattern[t] = looks[t].pattern;
    scale[t] = static_cast<float>(looks[t].pattern_scale);
  }
  glUniform3fv(loc("uBase"), kMaxTypes, base);
  glUniform3fv(loc("uSecond"), kMaxTypes, second);
  glUniform1iv(loc("uPattern"), kMaxTypes, pattern);
  glUniform1fv(loc("uScale"), kMaxTypes, scale);
  glUniform1fv(loc("uDeform"), kMaxTypes, deformable.data());
}

}  // namespace ssma_sim
