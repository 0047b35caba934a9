#include "mbasic/common/camera.hpp"

#include <cmath>
#include <string>

namespace mbasic {

namespace {
constexpr int kMaxImageSide = 16384;
}

Result<PinholeCamera> PinholeCamera::create(double fx, double fy, double cx, double cy, int width, int height) {
  if (!(std::isfinite(fx) && fx > 0.0) || !(std::isfinite(fy) && fy > 0.0))
    return make_error(ErrorCode::invalid_argument, "camera: focal length must be finite and positive (got fx=" +
                                                       std::to_string(fx) + ", fy=" + std::to_string(fy) + ")");
  if (!std::isfinite(cx) || !std::isfinite(cy))
    return make_error(ErrorCode::invalid_argument, "camera: principal point is not finite");
  if (width < 1 || height < 1 || width > kMaxImageSide || height > kMaxImageSide)
    return make_error(ErrorCode::invalid_argument, "camera: image size " + std::to_string(width) + "x" +
                                                       std::to_string(height) + " outside 1..16384");
  return PinholeCamera(fx, fy, cx, cy, width, height);
}

Result<PinholeCamera> PinholeCamera::create(double focal_px, int width, int height) {
  return create(focal_px, focal_px, 0.5 * (width - 1), 0.5 * (height - 1), width, height);
}

std::optional<Vec2> PinholeCamera::project(const Vec3& p) const noexcept {
  if (!is_finite(p) || !(p.z > 0.0)) return std::nullopt;
  return Vec2(fx_ * p.x / p.z + cx_, fy_ * p.y / p.z + cy_);
}

Result<Vec3> PinholeCamera::back_project(const Vec2& pixel, double depth) const {
  if (!is_finite(pixel)) return make_error(ErrorCode::invalid_argument, "back_project: pixel is not finite");
  if (!(std::isfinite(depth) && depth > 0.0))
    return make_error(ErrorCode::invalid_argument, "back_project: depth must be finite and > 0");
  return ray(pixel) * depth;
}

Vec3 PinholeCamera::ray(const Vec2& pixel) const noexcept {
  return Vec3((pixel.x - cx_) / fx_, (pixel.y - cy_) / fy_, 1.0);
}

bool PinholeCamera::in_image(const Vec2& p) const noexcept {
  return is_finite(p) && p.x >= -0.5 && p.y >= -0.5 && p.x < width_ - 0.5 && p.y < height_ - 0.5;
}

}  // namespace mbasic
