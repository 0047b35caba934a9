#include <epoxy/egl.h>
#include <epoxy/gl.h>

#include <cstdio>
#include <string>

#include "mbasic/decoder/gl_context.hpp"

namespace mbasic::decoder {
namespace {

std::string egl_error_text() {
  char buf[32];
  std::snprintf(buf, sizeof buf, "EGL error 0x%04x", static_cast<unsigned>(eglGetError()));
  return buf;
}

class EglContext final : public GlContext {
 public:
  EglContext(EGLDisplay d, EGLContext c) : display_(d), context_(c) {}
  ~EglContext() override {
    eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(display_, context_);
    eglTerminate(display_);
  }
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

  Result<void> make_current() override {
    if (!eglMakeCurrent(display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context_))
      return make_error(ErrorCode::unavailable, "EGL: cannot make the context current: " + egl_error_text());
    return {};
  }
  std::string description() const override {
    const auto* vendor = reinterpret_cast<const char*>(glGetString(GL_VENDOR));
    const auto* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
    const auto* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
    return std::string(vendor ? vendor : "?") + ", " + (renderer ? renderer : "?") + ", " + (version ? version : "?");
  }

 private:
  EGLDisplay display_;
  EGLContext context_;
};

}  // namespace

Result<std::unique_ptr<GlContext>> create_headless_context() {
  const char* client_ext = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (!client_ext || std::string(client_ext).find("EGL_MESA_platform_surfaceless") == std::string::npos)
    return make_error(ErrorCode::unavailable,
                      "EGL: the surfaceless platform (EGL_MESA_platform_surfaceless) is not available");
  EGLDisplay display = eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  if (display == EGL_NO_DISPLAY)
    return make_error(ErrorCode::unavailable, "EGL: no surfaceless display: " + egl_error_text());
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor))
    return make_error(ErrorCode::unavailable, "EGL: cannot initialise the display: " + egl_error_text());
  // The trap: without EGL_SURFACE_TYPE the default (window) matches nothing here and the
  // frames come out black; ask for pbuffer-capable configs and check that one came back.
  const EGLint config_attribs[] = {EGL_SURFACE_TYPE,
                                   EGL_PBUFFER_BIT,
                                   EGL_RENDERABLE_TYPE,
                                   EGL_OPENGL_BIT,
                                   EGL_RED_SIZE,
                                   8,
                                   EGL_GREEN_SIZE,
                                   8,
                                   EGL_BLUE_SIZE,
                                   8,
                                   EGL_DEPTH_SIZE,
                                   24,
                                   EGL_NONE};
  EGLConfig config = nullptr;
  EGLint count = 0;
  if (!eglChooseConfig(display, config_attribs, &config, 1, &count) || count < 1) {
    eglTerminate(display);
    return make_error(ErrorCode::unavailable, "EGL: no config for an OpenGL pbuffer context");
  }
  if (!eglBindAPI(EGL_OPENGL_API)) {
    eglTerminate(display);
    return make_error(ErrorCode::unavailable, "EGL: the OpenGL API is not available");
  }
  const EGLint context_attribs[] = {
      EGL_CONTEXT_MAJOR_VERSION,           3,       EGL_CONTEXT_MINOR_VERSION, 3, EGL_CONTEXT_OPENGL_PROFILE_MASK,
      EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
  EGLContext context = eglCreateContext(display, config, EGL_NO_CONTEXT, context_attribs);
  if (context == EGL_NO_CONTEXT) {
    eglTerminate(display);
    return make_error(ErrorCode::unavailable, "EGL: cannot create an OpenGL 3.3 core context: " + egl_error_text());
  }
  auto ctx = std::make_unique<EglContext>(display, context);
  if (auto ok = ctx->make_current(); !ok) return ok.error();
  return std::unique_ptr<GlContext>(std::move(ctx));
}

}  // namespace mbasic::decoder
