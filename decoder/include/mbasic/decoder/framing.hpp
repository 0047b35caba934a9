#pragma once
// The view that frames the face (the decoder's default, --view framed): the decoded head's
// rotation as it is, moved to the distance where the face (crown to chin) fills a share of
// the frame's height, its position in the frame following the decoded translation's slow drift (a
// first-order low-pass) but not its frame-to-frame noise. --view camera renders the
// decoded pose unchanged, through the encoder's camera (overlays, measurements).

#include <optional>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/head_model.hpp"
#include "mbasic/common/params.hpp"

namespace mbasic::decoder {

enum class View { framed, camera };
Result<View> view_from_name(const std::string& name);  // "framed" | "camera"

struct FramingOptions {
  double fill = 2.0 / 3.0;      // the face's share (crown to chin) of the frame height
  double centre_height = 0.45;  // where the face's centre sits, from the top (a portrait's: a little high)
  double drift_time_s = 1.5;    // the low-pass's time constant on the head's position
  double max_offset = 0.15;     // the drift may move the head's centre this share of the frame from its middle
};

class FramingCamera {
 public:
  FramingCamera(const HeadModel& head, const PinholeCamera& camera, FramingOptions options = {});
  // The framed pose for a decoded one, dt_s after the previous call (the first call, or one
  // after reset(), takes the decoded position as it is).
  HeadPose frame(const HeadPose& decoded, double dt_s);
  void reset() { smoothed_.reset(); }
  double distance_mm() const noexcept { return distance_mm_; }

 private:
  FramingOptions options_;
  PinholeCamera camera_;
  Vec3 centre_head_{0.0};  // the skin's bounding-box centre, head frame
  double distance_mm_ = 600;
  std::optional<Vec3> smoothed_;  // the head centre's direction (x/z, y/z, 1), low-passed
};

}  // namespace mbasic::decoder
