#include "judged_series.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "fidelity.hpp"

namespace mbasic::testing {
namespace {

// The definitions (docs/benchmarks/fidelity.md): a blink on the camera is its lid
// aperture under 0.6 of its median for 2 frames or more; the display shows it when its own
// dips under 0.75 of its median within 3 frames of it.
constexpr double kCameraBlinkFraction = 0.6;
constexpr int kCameraBlinkMinFrames = 2;
constexpr double kDisplayBlinkFraction = 0.75;
constexpr int kBlinkToleranceFrames = 3;
constexpr double kDriftWindowSeconds = 30;
constexpr double kRadToDeg = 57.29577951308232;

double distance(const Vec2& a, const Vec2& b) { return std::hypot(a.x - b.x, a.y - b.y); }
Vec2 mid(const Vec2& a, const Vec2& b) { return Vec2((a.x + b.x) / 2, (a.y + b.y) / 2); }
nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
double spread(const std::vector<double>& v) { return quantile(v, 0.95) - quantile(v, 0.05); }

// The mean distance between two sides' deviations from their own median shapes.
double deviation(const std::array<Vec2, kCorePointCount>& a, const std::array<Vec2, kCorePointCount>& median_a,
                 const std::array<Vec2, kCorePointCount>* b, const std::array<Vec2, kCorePointCount>* median_b) {
  double sum = 0;
  for (std::size_t k = 0; k < kCorePointCount; ++k) {
    Vec2 d(a[k].x - median_a[k].x, a[k].y - median_a[k].y);
    if (b) d = Vec2(d.x - ((*b)[k].x - (*median_b)[k].x), d.y - ((*b)[k].y - (*median_b)[k].y));
    sum += std::hypot(d.x, d.y);
  }
  return sum / kCorePointCount;
}

std::array<Vec2, kCorePointCount> median_shape(const std::vector<std::array<Vec2, kCorePointCount>>& shapes) {
  std::array<Vec2, kCorePointCount> out{};
  std::vector<double> xs, ys;
  for (std::size_t k = 0; k < kCorePointCount; ++k) {
    xs.clear(), ys.clear();
    for (const auto& s : shapes) xs.push_back(s[k].x), ys.push_back(s[k].y);
    out[k] = Vec2(quantile(xs, 0.5), quantile(ys, 0.5));
  }
  return out;
}

bool near(const Event& a, const Event& b) {
  return a.first <= b.last + kBlinkToleranceFrames && b.first <= a.last + kBlinkToleranceFrames;
}

}  // namespace

const char* signal_name(Signal s) {
  switch (s) {
    case Signal::mouth_opening:
      return "mouth_opening";
    case Signal::mouth_width:
      return "mouth_width";
    case Signal::brow_height:
      return "brow_height";
    case Signal::lid_aperture:
      return "lid_aperture";
    case Signal::roll:
      return "roll";
    case Signal::yaw:
      return "yaw";
  }
  return "?";
}

std::array<double, kSignals.size()> face_signals(const FeaturePointSet& p) {
  using P = FeaturePointId;
  const Vec2 er = p.at(P::eye_r_outer), el = p.at(P::eye_l_outer);
  const double eyes = distance(er, el);
  // The eye line's unit direction and its normal pointing up the face (image y grows down).
  const Vec2 u((el.x - er.x) / eyes, (el.y - er.y) / eyes), up(u.y, -u.x);
  double brow = 0;
  for (const P b : {P::brow_r_outer, P::brow_r_mid, P::brow_r_inner, P::brow_l_outer, P::brow_l_mid, P::brow_l_inner}) {
    const Vec2 q = p.at(b);
    brow += ((q.x - er.x) * up.x + (q.y - er.y) * up.y) / eyes;
  }
  const double lids =
      (distance(p.at(P::lid_r_upper), p.at(P::lid_r_lower)) + distance(p.at(P::lid_l_upper), p.at(P::lid_l_lower))) /
      2 / eyes;
  const Vec2 nose = mid(p.at(P::nostril_r), p.at(P::nostril_l)), eyes_mid = mid(er, el);
  return {
      distance(mid(p.at(P::lip_upper_r), p.at(P::lip_upper_l)), mid(p.at(P::lip_lower_r), p.at(P::lip_lower_l))) / eyes,
      distance(p.at(P::mouth_r), p.at(P::mouth_l)) / eyes,
      brow / 6,
      lids,
      std::atan2(u.y, u.x) * kRadToDeg,
      ((nose.x - eyes_mid.x) * u.x + (nose.y - eyes_mid.y) * u.y) / eyes};
}

std::array<Vec2, kCorePointCount> eye_aligned(const FeaturePointSet& p) {
  const Vec2 er = p.at(FeaturePointId::eye_r_outer), el = p.at(FeaturePointId::eye_l_outer);
  const double dx = el.x - er.x, dy = el.y - er.y, d2 = dx * dx + dy * dy;
  std::array<Vec2, kCorePointCount> out{};
  for (std::size_t k = 0; k < kCorePointCount; ++k) {
    const double x = p.position[k].x - er.x, y = p.position[k].y - er.y;
    out[k] = Vec2((x * dx + y * dy) / d2, (y * dx - x * dy) / d2);  // rotate by minus the eye line's angle, scale
  }
  return out;
}

std::vector<Event> dips(const std::vector<int>& frames, const std::vector<double>& aperture, double fraction,
                        int min_frames) {
  std::vector<Event> out;
  const double below = fraction * quantile(aperture, 0.5);
  for (std::size_t i = 0; i < aperture.size();) {
    if (!(aperture[i] < below)) {
      ++i;
      continue;
    }
    std::size_t j = i;
    while (j + 1 < aperture.size() && aperture[j + 1] < below) ++j;
    if (static_cast<int>(j - i + 1) >= min_frames) out.push_back({frames[i], frames[j]});
    i = j + 1;
  }
  return out;
}

void JudgedSeries::Side::add(const FeaturePointSet& p, std::size_t entry) {
  signals.push_back(face_signals(p));
  aligned.push_back(eye_aligned(p));
  at.push_back(entry);
}

std::vector<double> JudgedSeries::Side::signal(Signal s) const {
  std::vector<double> v;
  for (const auto& x : signals) v.push_back(x[static_cast<std::size_t>(s)]);
  return v;
}

void JudgedSeries::add(int frame, const FeaturePointSet& camera, const FeaturePointSet& display,
                       const FeaturePointSet* pose_only, const FeaturePointSet* tracker) {
  const std::size_t entry = frames_.size();
  frames_.push_back(frame);
  camera_.add(camera, entry);
  display_.add(display, entry);
  if (pose_only) pose_only_.add(*pose_only, entry);
  if (tracker) tracker_.add(*tracker, entry);
}

JudgedSeries JudgedSeries::slice(int first, int last) const {
  JudgedSeries out(fps_);
  std::vector<std::size_t> entry_of(frames_.size(), SIZE_MAX);
  for (std::size_t i = 0; i < frames_.size(); ++i)
    if (frames_[i] >= first && frames_[i] <= last) entry_of[i] = out.frames_.size(), out.frames_.push_back(frames_[i]);
  const auto copy = [&](const Side& from, Side& to) {
    for (std::size_t i = 0; i < from.at.size(); ++i) {
      const std::size_t e = entry_of[from.at[i]];
      if (e == SIZE_MAX) continue;
      to.signals.push_back(from.signals[i]), to.aligned.push_back(from.aligned[i]), to.at.push_back(e);
    }
  };
  copy(camera_, out.camera_), copy(display_, out.display_), copy(pose_only_, out.pose_only_),
      copy(tracker_, out.tracker_);
  return out;
}

nlohmann::json JudgedSeries::summary(int first, int last) const {
  if (!frames_.empty() && (frames_.front() < first || frames_.back() > last)) {
    nlohmann::json part = slice(first, last).summary();
    part["from_frame"] = first;
    if (last != std::numeric_limits<int>::max()) part["to_frame"] = last;
    return part;
  }
  nlohmann::json out;
  out["frames_judged"] = frames_.size();
  // A side against the camera's judge on the entries it has: (camera's values, its values).
  const auto paired = [&](const Side& side, Signal s) {
    std::vector<double> cam, other;
    for (std::size_t i = 0; i < side.at.size(); ++i)
      cam.push_back(camera_.signals[side.at[i]][static_cast<std::size_t>(s)]),
          other.push_back(side.signals[i][static_cast<std::size_t>(s)]);
    return std::pair(cam, other);
  };
  for (const Signal s : kSignals) {
    nlohmann::json j;
    j["range_camera"] = number_or_null(spread(camera_.signal(s)));
    for (const auto& [name, side] : {std::pair<const char*, const Side*>{"display", &display_},
                                     {"pose_only", &pose_only_},
                                     {"ceiling", &tracker_}}) {
      if (side->at.empty()) continue;
      const auto [cam, other] = paired(*side, s);
      j[name] = {{"r", number_or_null(pearson(cam, other))},
                 {"range_ratio", number_or_null(spread(other) / spread(cam))}};
    }
    out["signals"][signal_name(s)] = j;
  }
  // Deviation from each side's own median shape, eye-aligned: a still face deviates by zero.
  const auto cam_median = median_shape(camera_.aligned);
  const auto deviation_median = [&](const Side* side) {
    std::vector<double> e;
    if (!side) {
      for (const auto& a : camera_.aligned) e.push_back(deviation(a, cam_median, nullptr, nullptr));
    } else {
      if (side->at.empty()) return std::nan("");
      const auto m = median_shape(side->aligned);
      for (std::size_t i = 0; i < side->at.size(); ++i)
        e.push_back(deviation(camera_.aligned[side->at[i]], cam_median, &side->aligned[i], &m));
    }
    return quantile(e, 0.5);
  };
  const double shown = deviation_median(&display_), still = deviation_median(nullptr),
               pose = deviation_median(&pose_only_), ceiling = deviation_median(&tracker_);
  out["deviation_median"] = {{"display", number_or_null(shown)},
                             {"still_face", number_or_null(still)},
                             {"pose_only", number_or_null(pose)},
                             {"ceiling", number_or_null(ceiling)}};
  // How much of the way from a still face to the ceiling the display goes (1: all of it).
  out["deviation_gap_closed"] = number_or_null((still - shown) / (still - ceiling));

  const auto cam_blinks =
      dips(frames_, camera_.signal(Signal::lid_aperture), kCameraBlinkFraction, kCameraBlinkMinFrames);
  const auto disp_blinks = dips(frames_, display_.signal(Signal::lid_aperture), kDisplayBlinkFraction, 1);
  const auto count_near = [](const std::vector<Event>& a, const std::vector<Event>& b) {
    int n = 0;
    for (const auto& x : a) n += std::any_of(b.begin(), b.end(), [&](const Event& y) { return near(x, y); });
    return n;
  };
  const int false_events = static_cast<int>(disp_blinks.size()) - count_near(disp_blinks, cam_blinks);
  nlohmann::json camera_events = nlohmann::json::array();
  for (const auto& e : cam_blinks) camera_events.push_back({e.first, e.last});
  out["blinks"] = {{"camera_events", cam_blinks.size()},
                   {"shown", count_near(cam_blinks, disp_blinks)},
                   {"display_events", disp_blinks.size()},
                   {"false_events", false_events},
                   {"false_rate", disp_blinks.empty() ? nlohmann::json(nullptr)
                                                      : nlohmann::json(false_events / double(disp_blinks.size()))},
                   {"camera_event_frames", camera_events}};

  // The mouth's drift: the judge's opening, display less camera, its median per window.
  const std::size_t mo = static_cast<std::size_t>(Signal::mouth_opening);
  nlohmann::json windows = nlohmann::json::array();
  double worst = 0;
  const int per_window = std::max(1, static_cast<int>(std::lround(kDriftWindowSeconds * fps_)));
  for (std::size_t i = 0; i < frames_.size();) {
    const int window = frames_[i] / per_window;
    std::vector<double> d;
    for (; i < frames_.size() && frames_[i] / per_window == window; ++i)
      d.push_back(display_.signals[i][mo] - camera_.signals[i][mo]);
    const double m = quantile(d, 0.5);
    windows.push_back({{"from_s", window * kDriftWindowSeconds}, {"frames", d.size()}, {"median", m}});
    if (std::abs(m) > std::abs(worst)) worst = m;
  }
  out["mouth_drift"] = {{"window_s", kDriftWindowSeconds}, {"worst_window_median", worst}, {"windows", windows}};
  return out;
}

Result<void> JudgedSeries::plot(const std::string& path, const std::string& title) const {
  constexpr int kWidth = 1600, kPanel = 150, kLeft = 130, kTop = 30;
  const std::array<Signal, 5> shown = {Signal::mouth_opening, Signal::mouth_width, Signal::brow_height,
                                       Signal::lid_aperture, Signal::roll};
  cv::Mat img(kTop + kPanel * static_cast<int>(shown.size()) + 30, kWidth, CV_8UC3, cv::Scalar(255, 255, 255));
  const std::string legend = pose_only_.signals.empty()
                                 ? "   black: camera   red: display   (the judge on each)"
                                 : "   black: camera   red: display   grey: pose only   (the judge on each)";
  cv::putText(img, title + legend, {10, 20}, cv::FONT_HERSHEY_SIMPLEX, 0.5, {0, 0, 0}, 1, cv::LINE_AA);
  if (frames_.empty()) return make_error(ErrorCode::invalid_argument, "plot: no judged frames");
  const double first = frames_.front(), last = std::max<double>(frames_.back(), first + 1);
  const auto x_of = [&](int frame) { return kLeft + (kWidth - kLeft - 10) * (frame - first) / (last - first); };
  for (std::size_t p = 0; p < shown.size(); ++p) {
    const int top = kTop + kPanel * static_cast<int>(p);
    const auto cam = camera_.signal(shown[p]), disp = display_.signal(shown[p]);
    std::vector<double> both = cam;
    both.insert(both.end(), disp.begin(), disp.end());
    const double lo = quantile(both, 0.005), hi = std::max(quantile(both, 0.995), lo + 1e-6);
    const auto y_of = [&](double v) {
      return top + 10 + (kPanel - 20) * (1 - (std::clamp(v, lo, hi) - lo) / (hi - lo));
    };
    cv::rectangle(img, cv::Point(kLeft, top + 5), cv::Point(kWidth - 10, top + kPanel - 5), {200, 200, 200});
    cv::putText(img, signal_name(shown[p]), {5, top + kPanel / 2}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1,
                cv::LINE_AA);
    char range[64];
    std::snprintf(range, sizeof range, "%.3g..%.3g", lo, hi);
    cv::putText(img, range, {5, top + kPanel / 2 + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.35, {80, 80, 80}, 1, cv::LINE_AA);
    const auto draw = [&](const Side& side, const std::vector<double>& v, const cv::Scalar& colour) {
      std::vector<cv::Point> line;
      for (std::size_t i = 0; i < v.size(); ++i)
        line.emplace_back(static_cast<int>(x_of(frames_[side.at[i]])), static_cast<int>(y_of(v[i])));
      cv::polylines(img, line, false, colour, 1, cv::LINE_AA);
    };
    if (!pose_only_.at.empty()) draw(pose_only_, pose_only_.signal(shown[p]), {170, 170, 170});
    draw(camera_, cam, {0, 0, 0});
    draw(display_, disp, {0, 0, 220});
  }
  char axis[96];
  std::snprintf(axis, sizeof axis, "frames %d..%d (%.0f s)", frames_.front(), frames_.back(),
                (frames_.back() - frames_.front()) / fps_);
  cv::putText(img, axis, {kLeft, img.rows - 10}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  if (!cv::imwrite(path, img)) return make_error(ErrorCode::io_error, "plot: cannot write " + path);
  return {};
}

}  // namespace mbasic::testing
