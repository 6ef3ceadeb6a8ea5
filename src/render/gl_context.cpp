#include "posa/render/gl_context.hpp"

#include <dlfcn.h>

#include <cstdint>
#include <cstdlib>
#include <mutex>
#include <string>
#include <vector>

#include "posa/core/error.hpp"

namespace posa::render {
namespace {

// The few EGL and OSMesa names used, declared here so that the build
// needs neither library's headers (their values are fixed by the EGL 1.5
// and OSMesa specifications).
using EGLDisplay = void*;
using EGLConfig = void*;
using EGLContext = void*;
using EGLint = std::int32_t;
using EGLenum = unsigned int;
constexpr EGLint kEglNone = 0x3038, kEglSurfaceType = 0x3033, kEglPbufferBit = 0x0001;
constexpr EGLint kEglRedSize = 0x3024, kEglGreenSize = 0x3023, kEglBlueSize = 0x3022;
constexpr EGLint kEglAlphaSize = 0x3021, kEglDepthSize = 0x3025, kEglStencilSize = 0x3026;
constexpr EGLint kEglRenderableType = 0x3040, kEglOpenglBit = 0x0008;
constexpr EGLenum kEglOpenglApi = 0x30A2, kEglPlatformSurfacelessMesa = 0x31DD;
constexpr unsigned kGlRgba = 0x1908, kGlUnsignedByte = 0x1401, kGlRenderer = 0x1F01;

using GetString = const unsigned char* (*)(unsigned);

std::string gl_renderer(void* get_string) {
  if (get_string == nullptr) return "unknown";
  const unsigned char* s = reinterpret_cast<GetString>(get_string)(kGlRenderer);
  return s == nullptr ? "unknown" : reinterpret_cast<const char*>(s);
}

// dlsym as a typed function pointer; null when absent.
template <class F>
F symbol(void* lib, const char* name) {
  return reinterpret_cast<F>(dlsym(lib, name));
}

std::string dl_error() {
  const char* e = dlerror();
  return e == nullptr ? "unknown error" : e;
}

class EglContext final : public GlContext {
 public:
  EglContext() {
    // Global, so that MuJoCo's GL loader finds eglGetProcAddress.
    lib_ = dlopen("libEGL.so.1", RTLD_NOW | RTLD_GLOBAL);
    if (lib_ == nullptr) throw Error("cannot open libEGL.so.1 (" + dl_error() + ")");
    const auto get_proc = symbol<void* (*)(const char*)>(lib_, "eglGetProcAddress");
    const auto get_display =
        symbol<EGLDisplay (*)(EGLenum, void*, const EGLint*)>(lib_, "eglGetPlatformDisplay");
    const auto init = symbol<unsigned (*)(EGLDisplay, EGLint*, EGLint*)>(lib_, "eglInitialize");
    const auto choose =
        symbol<unsigned (*)(EGLDisplay, const EGLint*, EGLConfig*, EGLint, EGLint*)>(
            lib_, "eglChooseConfig");
    const auto bind = symbol<unsigned (*)(EGLenum)>(lib_, "eglBindAPI");
    const auto create = symbol<EGLContext (*)(EGLDisplay, EGLConfig, EGLContext, const EGLint*)>(
        lib_, "eglCreateContext");
    current_ = symbol<unsigned (*)(EGLDisplay, void*, void*, EGLContext)>(lib_, "eglMakeCurrent");
    destroy_ = symbol<unsigned (*)(EGLDisplay, EGLContext)>(lib_, "eglDestroyContext");
    if (get_proc == nullptr || get_display == nullptr || init == nullptr || choose == nullptr ||
        bind == nullptr || create == nullptr || current_ == nullptr || destroy_ == nullptr)
      throw Error("libEGL.so.1 lacks the EGL 1.5 functions");
    display_ = get_display(kEglPlatformSurfacelessMesa, nullptr, nullptr);
    EGLint major = 0, minor = 0;
    if (display_ == nullptr || init(display_, &major, &minor) == 0)
      throw Error("no EGL display on Mesa's surfaceless platform (is libegl-mesa0 installed?)");
    const EGLint attributes[] = {kEglSurfaceType,
                                 kEglPbufferBit,
                                 kEglRedSize,
                                 8,
                                 kEglGreenSize,
                                 8,
                                 kEglBlueSize,
                                 8,
                                 kEglAlphaSize,
                                 8,
                                 kEglDepthSize,
                                 24,
                                 kEglStencilSize,
                                 8,
                                 kEglRenderableType,
                                 kEglOpenglBit,
                                 kEglNone};
    EGLConfig config = nullptr;
    EGLint configs = 0;
    if (choose(display_, attributes, &config, 1, &configs) == 0 || configs < 1)
      throw Error("EGL offers no RGBA8 configuration with a depth buffer for OpenGL");
    if (bind(kEglOpenglApi) == 0) throw Error("EGL cannot bind the OpenGL API");
    context_ = create(display_, config, nullptr, nullptr);
    if (context_ == nullptr) throw Error("EGL cannot create an OpenGL context");
    if (current_(display_, nullptr, nullptr, context_) == 0)
      throw Error("EGL cannot make a surfaceless context current");
    renderer_ = gl_renderer(get_proc("glGetString"));
  }
  ~EglContext() override {
    if (context_ != nullptr) {
      current_(display_, nullptr, nullptr, nullptr);
      destroy_(display_, context_);
    }
    // The display stays initialised (eglGetPlatformDisplay gives every
    // context of the process the same one) and the library loaded (Mesa
    // registers exit handlers).
  }
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

  [[nodiscard]] std::string backend() const override { return "egl"; }
  [[nodiscard]] std::string renderer() const override { return renderer_; }

 private:
  void* lib_ = nullptr;
  EGLDisplay display_ = nullptr;
  EGLContext context_ = nullptr;
  unsigned (*current_)(EGLDisplay, void*, void*, EGLContext) = nullptr;
  unsigned (*destroy_)(EGLDisplay, EGLContext) = nullptr;
  std::string renderer_;
};

class OsMesaContext final : public GlContext {
 public:
  OsMesaContext() {
    lib_ = dlopen("libOSMesa.so.8", RTLD_NOW | RTLD_GLOBAL);
    if (lib_ == nullptr) throw Error("cannot open libOSMesa.so.8 (" + dl_error() + ")");
    const auto create =
        symbol<void* (*)(unsigned, int, int, int, void*)>(lib_, "OSMesaCreateContextExt");
    current_ =
        symbol<unsigned char (*)(void*, void*, unsigned, int, int)>(lib_, "OSMesaMakeCurrent");
    const auto get_proc = symbol<void* (*)(const char*)>(lib_, "OSMesaGetProcAddress");
    destroy_ = symbol<void (*)(void*)>(lib_, "OSMesaDestroyContext");
    if (create == nullptr || current_ == nullptr || get_proc == nullptr || destroy_ == nullptr)
      throw Error("libOSMesa.so.8 lacks the OSMesa functions");
    context_ = create(kGlRgba, 24, 8, 0, nullptr);
    if (context_ == nullptr) throw Error("OSMesa cannot create a context");
    // MuJoCo draws into a framebuffer object of its own (mjFB_OFFSCREEN);
    // the context's own buffer only has to exist.
    buffer_.resize(4 * kSide * kSide);
    if (current_(context_, buffer_.data(), kGlUnsignedByte, kSide, kSide) == 0)
      throw Error("OSMesa cannot make its context current");
    renderer_ = gl_renderer(get_proc("glGetString"));
  }
  ~OsMesaContext() override {
    if (context_ == nullptr) return;
    current_(nullptr, nullptr, 0, 0, 0);  // releases the context's framebuffer
    destroy_(context_);
  }
  OsMesaContext(const OsMesaContext&) = delete;
  OsMesaContext& operator=(const OsMesaContext&) = delete;

  [[nodiscard]] std::string backend() const override { return "osmesa"; }
  [[nodiscard]] std::string renderer() const override { return renderer_; }

 private:
  static constexpr int kSide = 16;
  void* lib_ = nullptr;
  void* context_ = nullptr;
  unsigned char (*current_)(void*, void*, unsigned, int, int) = nullptr;
  void (*destroy_)(void*) = nullptr;
  std::vector<unsigned char> buffer_;
  std::string renderer_;
};

// The backend `choice` names (empty: EGL, then OSMesa).
std::unique_ptr<GlContext> make_context(const std::string& choice) {
  std::string egl_error, osmesa_error;
  if (choice != "osmesa") {
    try {
      return std::make_unique<EglContext>();
    } catch (const Error& e) {
      egl_error = e.what();
    }
  }
  if (choice != "egl") {
    try {
      return std::make_unique<OsMesaContext>();
    } catch (const Error& e) {
      osmesa_error = e.what();
    }
  }
  std::string tried;
  if (!egl_error.empty()) tried += "EGL: " + egl_error;
  if (!osmesa_error.empty()) {
    if (!tried.empty()) tried += "; ";
    tried += "OSMesa: " + osmesa_error;
  }
  throw Error("no headless OpenGL for rendering (" + tried +
              "); install Debian's libegl1 and libegl-mesa0, or libosmesa6");
}

}  // namespace

std::unique_ptr<GlContext> make_gl_context() {
  const char* forced = std::getenv("POSA_GL");
  std::string choice = forced == nullptr ? "" : forced;
  POSA_REQUIRE(choice.empty() || choice == "egl" || choice == "osmesa",
               "POSA_GL must be egl or osmesa, got '" + choice + "'");
  // MuJoCo loads its GL functions once per process, from the first
  // context's library: every later context must use the same backend.
  static std::mutex mutex;
  static std::string process_backend;
  const std::lock_guard<std::mutex> lock(mutex);
  POSA_REQUIRE(choice.empty() || process_backend.empty() || choice == process_backend,
               "POSA_GL=" + choice + ", but this process already renders with " + process_backend +
                   " (one GL backend per process)");
  if (!process_backend.empty()) choice = process_backend;
  std::unique_ptr<GlContext> context = make_context(choice);
  process_backend = context->backend();
  return context;
}

}  // namespace posa::render
