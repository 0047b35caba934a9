// FramingCamera: see framing.hpp.
#include "mbasic/decoder/framing.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mbasic::decoder {

Result<View> view_from_name(const std::string& name) {
  if (name == "framed") return View::framed;
  if (name == "camera") return View::camera;
  return make_error(ErrorCode::parse_error, "unknown view \"" + name + "\" (framed, camera)");
}

FramingCamera::FramingCamera(const HeadModel& head, const PinholeCamera& camera, FramingOptions options)
    : options_(options), camera_(camera) {
  Vec3 lo(std::numeric_limits<double>::max()), hi(-std::numeric_limits<double>::max());
  for (std::size_t v = 0; v < head.skin_vertices; ++v) {
    const Vec3 p(head.positions[v].x, head.positions[v].y, head.positions[v].z);
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  // The face from the crown to the chin is what fills the frame (the neck below it is cut
  // wherever the mesh was); its centre is the point that is placed.
  const double chin_y = head.annotation.feature_points[index(FeaturePointId::chin)].y;
  centre_head_ = Vec3(0.5 * (lo.x + hi.x), 0.5 * (hi.y + chin_y), 0.5 * (lo.z + hi.z));
  // The face's height at the distance d spans about fy * height / d pixels; its front is
  // nearer than its centre, so the distance is refined on the face's projection, facing.
  const double height_mm = std::max(1.0, hi.y - chin_y);
  distance_mm_ = camera.fy() * height_mm / (options_.fill * camera.height());
  const Mat3 facing = facing_camera_rotation();
  for (int pass = 0; pass < 3; ++pass) {
    double top = std::numeric_limits<double>::max(), bottom = -top;
    for (std::size_t v = 0; v < head.skin_vertices; ++v) {
      const Vec3 p(head.positions[v].x, head.positions[v].y, head.positions[v].z);
      if (p.y < chin_y || p.z < centre_head_.z) continue;  // the face: the front half above the chin
      const Vec3 c = facing * (p - centre_head_) + Vec3(0, 0, distance_mm_);
      if (c.z <= 1.0) continue;
      const double y = camera.fy() * c.y / c.z;
      top = std::min(top, y);
      bottom = std::max(bottom, y);
    }
    if (!(bottom > top)) break;
    distance_mm_ *= (bottom - top) / (options_.fill * camera.height());
  }
}

HeadPose FramingCamera::frame(const HeadPose& decoded, double dt_s) {
  const Vec3 centre = decoded.head_to_camera.apply(centre_head_);
  const Vec3 direction(centre.x / centre.z, centre.y / centre.z, 1.0);
  if (!smoothed_ || !(dt_s >= 0)) {
    smoothed_ = direction;
  } else {
    const double a = 1.0 - std::exp(-dt_s / options_.drift_time_s);
    *smoothed_ += a * (direction - *smoothed_);
  }
  // The direction of the frame's middle, and how far from it the drift may take the head.
  const Vec3 middle((camera_.width() * 0.5 - camera_.cx()) / camera_.fx(),
                    (camera_.height() * options_.centre_height - camera_.cy()) / camera_.fy(), 1.0);
  const double reach_x = options_.max_offset * camera_.width() / camera_.fx();
  const double reach_y = options_.max_offset * camera_.height() / camera_.fy();
  const Vec3 at(middle.x + std::clamp(smoothed_->x - middle.x, -reach_x, reach_x),
                middle.y + std::clamp(smoothed_->y - middle.y, -reach_y, reach_y), 1.0);
  HeadPose out = decoded;
  out.head_to_camera.translation = at * distance_mm_ - decoded.head_to_camera.rotation * centre_head_;
  return out;
}

}  // namespace mbasic::decoder
