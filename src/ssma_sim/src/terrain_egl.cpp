// EGL set-up of the TerrainRenderer: the display search (shared by all renderers of the
// process) and the OpenGL 3.3 core context. See terrain_renderer_impl.h.
#include "terrain_renderer_impl.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

namespace ssma_sim {
namespace terrain_internal {

std::string eglErrorString() {
  std::ostringstream s;
  s << "EGL error 0x" << std::hex << eglGetError();
  return s.str();
}

namespace {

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

}  // namespace

void releaseDisplay(EGLDisplay d) {
  std::lock_guard<std::mutex> lock(g_display_mutex);
  if (--g_display_refs[d] <= 0) {
    g_display_refs.erase(d);
    eglTerminate(d);
  }
}

namespace {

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

}  // namespace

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

}  // namespace terrain_internal
}  // namespace ssma_sim
