#pragma once
// An OpenGL 3.3 core context behind one small interface, so the renderer does not care
// where it draws. Headless: EGL on Mesa's surfaceless platform (no X server, no GPU), the
// renderer draws into its own framebuffer object.

#include <functional>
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

// An interactive window (GLFW, OpenGL 3.3 core): needs a display (X11; xvfb-run works).
class WindowContext : public GlContext {
 public:
  virtual bool should_close() const = 0;
  virtual void request_close() = 0;
  // Shows the default framebuffer and processes window events (keys go to on_key).
  virtual void swap_and_poll() = 0;
  virtual void set_title(const std::string& title) = 0;
  virtual void framebuffer_size(int& width, int& height) const = 0;
  // Called with GLFW key codes on key press.
  std::function<void(int key)> on_key;
};
Result<std::unique_ptr<WindowContext>> create_window_context(int width, int height, const std::string& title);

}  // namespace mbasic::decoder
