// Private parts of the TerrainRenderer, shared by its sources (not installed):
//   terrain_egl.cpp       EGL set-up (display search shared by all renderers of the process)
//   terrain_meshes.cpp    GPU buffers and the instanced obstacle meshes
//   terrain_lod.cpp       terrain chunks with four levels of detail and skirts, type and tyre-mark textures
//   terrain_programs.cpp  shader programs, framebuffers and constant uniforms
//   terrain_renderer.cpp  construction, tyre marks and the per-frame render
#pragma once

#include "ssma_sim/terrain_renderer.h"

#define GL_GLEXT_PROTOTYPES 1
#define EGL_EGLEXT_PROTOTYPES 1
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/glcorearb.h>

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace ssma_sim {
namespace terrain_internal {

constexpr int kChunkCells = 16;  // 4 m at 0.25 m: small, so the LOD can drop close to the camera
constexpr int kLods = 4;         // strides 1, 2, 4, 8 grid cells
constexpr int kMaxTypes = 16;    // size of the per-type uniform arrays in the shader
constexpr double kTireRes = 0.1; // m per texel of the tyre-mark mask
constexpr double kLodErrorPixels = 1.0;  // coarsest LOD whose height error stays under this

std::string eglErrorString();

// Drops one renderer's reference to `d`; the last one terminates the display.
void releaseDisplay(EGLDisplay d);

struct EglContext {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  EGLSurface surface = EGL_NO_SURFACE;  // 1x1 pbuffer only without surfaceless contexts
};

// Tries, in order: Mesa's surfaceless platform (no X, no GPU needed), the EGL device
// platform (headless GPUs) and the default display. SSMA_EGL_PLATFORM=device|default
// moves that one to the front (e.g. to prefer an NVIDIA GPU over llvmpipe).
EglContext openContext();

// Saves the calling thread's current EGL context and restores it on destruction (or
// releases ours when there was none), so each public call leaves the thread as it found
// it: renderers work from any thread (one at a time each) and beside other GL code.
class ContextScope {
 public:
  ContextScope() : api_(eglQueryAPI()) {
    eglBindAPI(EGL_OPENGL_API);
    display_ = eglGetCurrentDisplay();
    context_ = eglGetCurrentContext();
    draw_ = eglGetCurrentSurface(EGL_DRAW);
    read_ = eglGetCurrentSurface(EGL_READ);
  }
  void enter(const EglContext& c) const {
    if (!eglMakeCurrent(c.display, c.surface, c.surface, c.context)) {
      throw std::runtime_error("TerrainRenderer: eglMakeCurrent: " + eglErrorString());
    }
  }
  ~ContextScope() {
    if (context_ != EGL_NO_CONTEXT) {
      eglMakeCurrent(display_, draw_, read_, context_);
    } else if (eglGetCurrentDisplay() != EGL_NO_DISPLAY) {
      eglMakeCurrent(eglGetCurrentDisplay(), EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    }
    eglBindAPI(api_);
  }

 private:
  EGLenum api_;
  EGLDisplay display_;
  EGLContext context_;
  EGLSurface draw_, read_;
};

// Fragment shaders are assembled as: version, `preamble` (extensions, defines), the
// shared noise/lighting code, then `frag`.
GLuint program(const char* vert, const std::string& frag, const char* what, const std::string& preamble = "");

struct Vertex {
  float p[3];
  float n[3];
};

struct ObjVertex {
  float p[3];
  float n[3];
  float part;
};

// One terrain tile: an AABB (skirts included) and an index range per LOD.
struct Chunk {
  Eigen::Vector3f lo, hi;
  std::array<size_t, kLods> first{};  // byte offset into the index buffer
  std::array<GLsizei, kLods> count{};
  std::array<float, kLods> error{};   // m, worst height error against the full grid
  uint32_t types = 0;                 // bit t set: terrain type t occurs in the tile
};

GLuint makeTexture(GLint internal, int w, int h, GLenum format, GLenum type, const void* data, GLint filter);

GLuint makeBuffer(GLenum target, size_t bytes, const void* data, GLenum usage);

// Float vertex attribute `index` of `size` components at byte `offset`.
void attribute(GLuint index, int size, GLsizei stride, size_t offset, GLuint divisor = 0);

// Unit tree: trunk (part 0) of radius 1 from z = -0.1 to 0.45 and three stacked cones
// (part 1) of the crown, radii relative to crown_radius, heights to the tree height.
void buildTree(std::vector<ObjVertex>* v, std::vector<uint32_t>* idx);

// Unit icosphere subdivided twice (320 triangles); the shader makes it lumpy.
void buildRock(std::vector<ObjVertex>* v, std::vector<uint32_t>* idx);

}  // namespace terrain_internal

struct TerrainRenderer::Impl {
  CameraModel camera;
  int width, height;
  terrain_internal::EglContext egl;
  // Deferred: terrain into a G-buffer, then one stencil-selected pass per terrain type
  // (needs ARB_shader_stencil_export); otherwise one forward pass with every pattern.
  bool deferred = false;
  GLuint fbo_g = 0, fbo_c = 0, color_rb = 0, depth_rb = 0, gpos_tex = 0, gnorm_tex = 0;
  GLuint terrain_prog = 0, object_prog = 0, sky_prog = 0;
  std::array<GLuint, 6> resolve_prog{};  // per pattern, deferred only
  GLuint terrain_vao = 0, terrain_vbo = 0, terrain_ibo = 0, type_tex = 0, tire_tex = 0, sky_vao = 0;
  GLuint obj_vao[2] = {0, 0}, obj_vbo[2] = {0, 0}, obj_ibo[2] = {0, 0}, inst_vbo[2] = {0, 0};
  GLsizei obj_index_count[2] = {0, 0};
  std::vector<TerrainLook> looks;  // per type
  std::vector<float> deformable;   // per type (kMaxTypes), 1 where tyres leave marks
  std::vector<terrain_internal::Chunk> chunks;
  // Obstacle instances by kind (0 tree, 1 rock): position, yaw, radius, height, crown
  // radius, shade; and a bounding sphere for culling.
  std::vector<std::array<float, 8>> instances[2];
  std::vector<Eigen::Vector4f> bounds[2];
  // Tyre-mark mask: CPU copy plus the texel rectangle not yet uploaded.
  int tire_w = 0, tire_h = 0;
  double tire_ox = 0, tire_oy = 0;
  std::vector<uint8_t> tire;
  int dirty_x0 = 1 << 30, dirty_y0 = 1 << 30, dirty_x1 = -1, dirty_y1 = -1;
  std::vector<uint8_t> readback;
  int triangles = 0;

  Impl(const World& world, const CameraModel& cam);
  ~Impl() { cleanup(); }
  void cleanup();                              // terrain_renderer.cpp
  void buildFramebuffers();                    // terrain_programs.cpp
  void buildTerrain(const World& w);           // terrain_lod.cpp
  void buildObjects(const World& w);           // terrain_meshes.cpp
  void setUniforms(GLuint p, const World& w);  // terrain_programs.cpp
};

}  // namespace ssma_sim
