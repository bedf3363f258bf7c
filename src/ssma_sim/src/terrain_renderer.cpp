// Headless OpenGL renderer of a World through EGL. See terrain_renderer.h.
//
// Layout: EGL set-up (display search shared by all renderers of the process), then the
// GPU resources (terrain chunks with four levels of detail and skirts, instanced
// obstacles, type and tyre-mark textures), then the per-frame render.
#include "ssma_sim/terrain_renderer.h"

#define GL_GLEXT_PROTOTYPES 1
#define EGL_EGLEXT_PROTOTYPES 1
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/glcorearb.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>

#include "terrain_shaders.h"

namespace ssma_sim {
namespace {

constexpr int kChunkCells = 16;  // 4 m at 0.25 m: small, so the LOD can drop close to the camera
constexpr int kLods = 4;         // strides 1, 2, 4, 8 grid cells
constexpr int kMaxTypes = 16;    // size of the per-type uniform arrays in the shader
constexpr double kTireRes = 0.1; // m per texel of the tyre-mark mask
constexpr double kLodErrorPixels = 1.0;  // coarsest LOD whose height error stays under this

std::string eglErrorString() {
  std::ostringstream s;
  s << "EGL error 0x" << std::hex << eglGetError();
  return s.str();
}

bool hasExtension(const char* list, const char* name) {
  if (list == nullptr) return false;
  const size_t n = std::strlen(name);
  for (const char* p = list; (p = std::strstr(p, name)) != nullptr; p += n) {
    if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
  }
  return false;
}

// eglTerminate tears down every context of a display, so a display shared by several
// renderers is terminated only when the last one releases it.
std::mutex g_display_mutex;
std::map<EGLDisplay, int> g_display_refs;

void releaseDisplay(EGLDisplay d) {
  std::lock_guard<std::mutex> lock(g_display_mutex);
  if (--g_display_refs[d] <= 0) {
    g_display_refs.erase(d);
    eglTerminate(d);
  }
}

struct EglContext {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  EGLSurface surface = EGL_NO_SURFACE;  // 1x1 pbuffer only without surfaceless contexts
};

// Initialises `d` and creates a desktop OpenGL 3.3 core context on it.
bool createContext(EGLDisplay d, EglContext* out, std::string* why) {
  if (d == EGL_NO_DISPLAY) { *why = "no display"; return false; }
  {
    std::lock_guard<std::mutex> lock(g_display_mutex);
    EGLint major = 0, minor = 0;
    if (!eglInitialize(d, &major, &minor)) { *why = "eglInitialize: " + eglErrorString(); return false; }
    ++g_display_refs[d];
  }
  auto fail = [&](const std::string& reason) { *why = reason; releaseDisplay(d); return false; };
  if (!eglBindAPI(EGL_OPENGL_API)) return fail("eglBindAPI(EGL_OPENGL_API): " + eglErrorString());
  const char* ext = eglQueryString(d, EGL_EXTENSIONS);
  const bool surfaceless = hasExtension(ext, "EGL_KHR_surfaceless_context");
  const EGLint cfg_attr[] = {EGL_SURFACE_TYPE, surfaceless ? 0 : EGL_PBUFFER_BIT,
                             EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
  EGLConfig cfg = nullptr;
  EGLint n = 0;
  if (!eglChooseConfig(d, cfg_attr, &cfg, 1, &n) || n < 1) {
    if (!surfaceless || !hasExtension(ext, "EGL_KHR_no_config_context")) {
      return fail("no EGL config with OpenGL support");
    }
    cfg = nullptr;  // EGL_NO_CONFIG_KHR
  }
  const EGLint ctx_attr[] = {EGL_CONTEXT_MAJOR_VERSION, 3, EGL_CONTEXT_MINOR_VERSION, 3,
                             EGL_CONTEXT_OPENGL_PROFILE_MASK,
                             EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
  out->context = eglCreateContext(d, cfg, EGL_NO_CONTEXT, ctx_attr);
  if (out->context == EGL_NO_CONTEXT) return fail("OpenGL 3.3 core context: " + eglErrorString());
  if (!surfaceless) {
    const EGLint pb_attr[] = {EGL_WIDTH, 1, EGL_HEIGHT, 1, EGL_NONE};
    out->surface = eglCreatePbufferSurface(d, cfg, pb_attr);
  }
  if (!eglMakeCurrent(d, out->surface, out->surface, out->context)) {
    const std::string reason = "eglMakeCurrent: " + eglErrorString();
    if (out->surface != EGL_NO_SURFACE) eglDestroySurface(d, out->surface);
    eglDestroyContext(d, out->context);
    return fail(reason);
  }
  out->display = d;
  return true;
}

// Tries, in order: Mesa's surfaceless platform (no X, no GPU needed), the EGL device
// platform (headless GPUs) and the default display. SSMA_EGL_PLATFORM=device|default
// moves that one to the front (e.g. to prefer an NVIDIA GPU over llvmpipe).
EglContext openContext() {
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  auto get_platform_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(
      eglGetProcAddress("eglGetPlatformDisplayEXT"));
  auto query_devices =
      reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  std::vector<std::string> order = {"surfaceless", "device", "default"};
  if (const char* env = std::getenv("SSMA_EGL_PLATFORM")) {
    auto it = std::find(order.begin(), order.end(), std::string(env));
    if (it != order.end()) std::rotate(order.begin(), it, it + 1);
  }
  std::string reasons;
  EglContext ctx;
  for (const std::string& platform : order) {
    std::vector<EGLDisplay> displays;
    if (platform == "surfaceless") {
      if (!get_platform_display || !hasExtension(client, "EGL_MESA_platform_surfaceless")) {
        reasons += " surfaceless: not supported;";
        continue;
      }
      displays.push_back(get_platform_display(EGL_PLATFORM_SURFACELESS_MESA,
                                              reinterpret_cast<void*>(EGL_DEFAULT_DISPLAY), nullptr));
    } else if (platform == "device") {
      EGLDeviceEXT devices[16];
      EGLint count = 0;
      if (!get_platform_display || !query_devices || !hasExtension(client, "EGL_EXT_platform_device") ||
          !query_devices(16, devices, &count)) {
        reasons += " device: not supported;";
        continue;
      }
      for (EGLint i = 0; i < count; ++i) {
        displays.push_back(get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr));
      }
    } else {
      displays.push_back(eglGetDisplay(EGL_DEFAULT_DISPLAY));
    }
    for (EGLDisplay d : displays) {
      std::string why;
      if (createContext(d, &ctx, &why)) return ctx;
      reasons += " " + platform + ": " + why + ";";
    }
  }
  throw std::runtime_error("TerrainRenderer: no EGL display with an OpenGL 3.3 core context:" + reasons);
}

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

// Fragment shaders are assembled as: version, `preamble` (extensions, defines), the
// shared noise/lighting code, then `frag`.
GLuint program(const char* vert, const std::string& frag, const char* what,
               const std::string& preamble = "") {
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

GLuint makeBuffer(GLenum target, size_t bytes, const void* data, GLenum usage) {
  GLuint b = 0;
  glGenBuffers(1, &b);
  glBindBuffer(target, b);
  glBufferData(target, bytes, data, usage);
  return b;
}

// Float vertex attribute `index` of `size` components at byte `offset`.
void attribute(GLuint index, int size, GLsizei stride, size_t offset, GLuint divisor = 0) {
  glEnableVertexAttribArray(index);
  glVertexAttribPointer(index, size, GL_FLOAT, GL_FALSE, stride, reinterpret_cast<const void*>(offset));
  glVertexAttribDivisor(index, divisor);
}

// Unit tree: trunk (part 0) of radius 1 from z = -0.1 to 0.45 and three stacked cones
// (part 1) of the crown, radii relative to crown_radius, heights to the tree height.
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

// Unit icosphere subdivided twice (320 triangles); the shader makes it lumpy.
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

}  // namespace

struct TerrainRenderer::Impl {
  CameraModel camera;
  int width, height;
  EglContext egl;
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
  std::vector<Chunk> chunks;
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
  void cleanup();
  void buildFramebuffers();
  void buildTerrain(const World& w);
  void buildObjects(const World& w);
  void setUniforms(GLuint p, const World& w);
};

namespace {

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

}  // namespace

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
