#pragma once
// An OpenGL 3.3 core context behind one small interface, so the renderer does not care
// where it draws. Headless: EGL on Mesa's surfaceless platform (no X server, no GPU), the
// renderer draws into its own framebuffer object.

#include <memory>
#include <string>

#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

class GlContext {
 public:
  virtual ~GlContext() = default;
  virtual Result<void> make_current() = 0;
  virtual std::string description() const = 0;  // GL vendor, renderer, version
};

// EGL_PLATFORM_SURFACELESS_MESA, OpenGL 3.3 core. ErrorCode::unavailable with the reason
// when EGL, the platform or a matching config is missing.
Result<std::unique_ptr<GlContext>> create_headless_context();

}  // namespace mbasic::decoder
