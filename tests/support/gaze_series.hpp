#pragma once
// The judged runs' gaze (mbasic-bench fidelity --judge, mbasic-loopback on a file source):
// the eye model on the camera's frames and on the display's. Header-only: the two users link
// the encoder already.
#include <array>
#include <cmath>
#include <limits>
#include <optional>
#include <vector>

#include <nlohmann/json.hpp>

#include "fidelity.hpp"
#include "mbasic/common/feature_points.hpp"
#include "mbasic/encoder/mesh.hpp"

namespace mbasic::testing {

// The gaze as the eye model sees it, on the camera's frames and on the display's: each iris's
// place between its eye's corners (along the corners' line and across it, over their distance:
// encoder::eye_place), both eyes' mean. The system's own tracker on both sides: it judges
// itself (dlib has no irises).
class GazeSeries {
 public:
  static std::optional<std::array<double, 2>> place(const FeaturePointSet& p) {
    using P = FeaturePointId;
    if (!p.irises_complete()) return std::nullopt;
    const auto at = [&](P id) {
      const Vec2 v = p.at(id);
      return cv::Point2f(static_cast<float>(v.x), static_cast<float>(v.y));
    };
    const cv::Point2f r = encoder::eye_place(at(P::iris_r), at(P::eye_r_outer), at(P::eye_r_inner));
    const cv::Point2f l = encoder::eye_place(at(P::iris_l), at(P::eye_l_inner), at(P::eye_l_outer));
    return std::array<double, 2>{0.5 * (r.x + l.x), 0.5 * (r.y + l.y)};
  }
  void add(int frame, const FeaturePointSet& camera, const FeaturePointSet& display) {
    const auto c = place(camera), d = place(display);
    if (!c || !d) return;
    frames_.push_back(frame);
    camera_.push_back(*c);
    display_.push_back(*d);
  }
  nlohmann::json summary(int first = 0, int last = std::numeric_limits<int>::max()) const {
    nlohmann::json out = {{"judge", "the eye model (the system's tracker) on both sides: it judges itself"}};
    const char* axes[2] = {"horizontal", "vertical"};
    std::size_t n = 0;
    for (int a = 0; a < 2; ++a) {
      std::vector<double> c, d;
      for (std::size_t i = 0; i < frames_.size(); ++i)
        if (frames_[i] >= first && frames_[i] <= last) c.push_back(camera_[i][a]), d.push_back(display_[i][a]);
      n = c.size();
      const double r = pearson(c, d);
      const double range_c = quantile(c, 0.95) - quantile(c, 0.05);
      const double range_d = quantile(d, 0.95) - quantile(d, 0.05);
      out[axes[a]] = {{"r", std::isfinite(r) ? nlohmann::json(r) : nlohmann::json(nullptr)},
                      {"range_ratio", range_c > 0 ? nlohmann::json(range_d / range_c) : nlohmann::json(nullptr)}};
    }
    out["frames"] = n;
    return out;
  }

 private:
  std::vector<int> frames_;
  std::vector<std::array<double, 2>> camera_, display_;
};

}  // namespace mbasic::testing
