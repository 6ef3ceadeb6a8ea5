#pragma once
// A headless OpenGL context for MuJoCo's renderer: no window, no display
// server. EGL on Mesa's surfaceless platform first (llvmpipe, or a GPU
// driver where the machine has one), OSMesa as the fallback; $POSA_GL
// (egl or osmesa) forces one. Both libraries are opened at run time
// (dlopen), so posa builds and trains without them and only rendering
// needs them: a machine without either gets one Error naming what each
// attempt said and the Debian packages that provide them.
//
// A context is current on the thread that created it; MuJoCo's mjr_*
// calls must run there.

#include <memory>
#include <string>

namespace posa::render {

class GlContext {
 public:
  virtual ~GlContext() = default;
  // "egl" or "osmesa".
  [[nodiscard]] virtual std::string backend() const = 0;
  // The GL renderer string (for example "llvmpipe (LLVM 15.0.6, 256 bits)").
  [[nodiscard]] virtual std::string renderer() const = 0;
};

// Creates a context and makes it current on the calling thread.
std::unique_ptr<GlContext> make_gl_context();

}  // namespace posa::render
