#pragma once
// The pinhole camera: focal length in pixels, principal point, image size. Camera frame is
// OpenCV's (x right, y down, z forward). As in OpenCV, pixel coordinate (u, v) is the centre
// of column u, row v, so (0, 0) is the centre of the top-left pixel. See docs/conventions.md.

#include <optional>

#include "mbasic/common/geometry.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic {

class PinholeCamera {
 public:
  // Validates: focal lengths finite and > 0, principal point finite, size in [1, 16384].
  static Result<PinholeCamera> create(double fx, double fy, double cx, double cy, int width, int height);
  // Square pixels, principal point at the image centre.
  static Result<PinholeCamera> create(double focal_px, int width, int height);

  double fx() const noexcept { return fx_; }
  double fy() const noexcept { return fy_; }
  double cx() const noexcept { return cx_; }
  double cy() const noexcept { return cy_; }
  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }

  // Camera-frame point (mm) to pixel. Empty for points at or behind the camera (z <= 0) or
  // non-finite input.
  std::optional<Vec2> project(const Vec3& p_camera) const noexcept;
  // Pixel plus depth z (mm, > 0) to camera-frame point.
  Result<Vec3> back_project(const Vec2& pixel, double depth) const;
  // Pixel to the ray direction (x, y, 1) through it; normalise it yourself if needed.
  Vec3 ray(const Vec2& pixel) const noexcept;
  bool in_image(const Vec2& pixel) const noexcept;

 private:
  PinholeCamera(double fx, double fy, double cx, double cy, int w, int h)
      : fx_(fx), fy_(fy), cx_(cx), cy_(cy), width_(w), height_(h) {}
  double fx_, fy_, cx_, cy_;
  int width_, height_;
};

}  // namespace mbasic
