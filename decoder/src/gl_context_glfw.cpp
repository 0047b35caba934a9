// The window path: GLFW owns the window and the context; epoxy resolves GL entry points.
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <epoxy/gl.h>

#include <string>

#include "mbasic/decoder/gl_context.hpp"

namespace mbasic::decoder {
namespace {

class GlfwWindow final : public WindowContext {
 public:
  explicit GlfwWindow(GLFWwindow* w) : window_(w) {
    glfwSetWindowUserPointer(window_, this);
    glfwSetKeyCallback(window_, [](GLFWwindow* win, int key, int, int action, int) {
      auto* self = static_cast<GlfwWindow*>(glfwGetWindowUserPointer(win));
      if (action == GLFW_PRESS && self->on_key) self->on_key(key);
    });
  }
  ~GlfwWindow() override {
    glfwDestroyWindow(window_);
    glfwTerminate();
  }
  GlfwWindow(const GlfwWindow&) = delete;
  GlfwWindow& operator=(const GlfwWindow&) = delete;

  Result<void> make_current() override {
    glfwMakeContextCurrent(window_);
    return {};
  }
  std::string description() const override {
    const auto* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    const auto* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
    return std::string("GLFW window, ") + (renderer ? renderer : "?") + ", " + (version ? version : "?");
  }
  bool should_close() const override { return glfwWindowShouldClose(window_); }
  void request_close() override { glfwSetWindowShouldClose(window_, GLFW_TRUE); }
  void swap_and_poll() override {
    glfwSwapBuffers(window_);
    glfwPollEvents();
  }
  void set_title(const std::string& title) override { glfwSetWindowTitle(window_, title.c_str()); }
  void framebuffer_size(int& width, int& height) const override { glfwGetFramebufferSize(window_, &width, &height); }

 private:
  GLFWwindow* window_;
};

}  // namespace

Result<std::unique_ptr<WindowContext>> create_window_context(int width, int height, const std::string& title) {
  if (!glfwInit()) {
    const char* why = nullptr;
    glfwGetError(&why);
    return make_error(ErrorCode::unavailable,
                      std::string("window: GLFW cannot start (no display?): ") + (why ? why : "unknown"));
  }
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  GLFWwindow* w = glfwCreateWindow(width, height, title.c_str(), nullptr, nullptr);
  if (!w) {
    const char* why = nullptr;
    glfwGetError(&why);
    glfwTerminate();
    return make_error(ErrorCode::unavailable,
                      std::string("window: cannot create an OpenGL 3.3 core window: ") + (why ? why : "unknown"));
  }
  glfwMakeContextCurrent(w);
  glfwSwapInterval(0);
  return std::unique_ptr<WindowContext>(std::make_unique<GlfwWindow>(w));
}

}  // namespace mbasic::decoder
