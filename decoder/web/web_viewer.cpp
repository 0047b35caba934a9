#include "web_viewer.hpp"

#include <algorithm>
#include <set>
#include <utility>

#include <nlohmann/json.hpp>

#include "mbasic/decoder/pose.hpp"
#include "web_head.hpp"

namespace mbasic::decoder::web {

namespace {
StreamSettings in_band_settings() {
  StreamSettings s;
  s.in_band = true;
  return s;
}
}  // namespace

WebViewer::WebViewer(HeadModel head)
    : head_(std::move(head)), face_(head_), surface_(head_surface(head_)), player_(face_, in_band_settings(), *this) {}

Result<std::unique_ptr<WebViewer>> WebViewer::create(std::string_view obj, std::string_view annotation_json) {
  auto head = load_web_head(obj, annotation_json);
  if (!head) return head.error();
  std::unique_ptr<WebViewer> v(new WebViewer(std::move(*head)));
  std::set<std::pair<std::uint32_t, std::uint32_t>> seen;
  for (const auto& t : v->surface_.triangles)
    for (int k = 0; k < 3; ++k) {
      const auto a = t[k], b = t[(k + 1) % 3];
      if (seen.insert({std::min(a, b), std::max(a, b)}).second) v->edges_.insert(v->edges_.end(), {a, b});
    }
  v->positions_ = v->head_.positions;
  v->normals_ = v->head_.normals;
  return v;
}

WebViewer::Outcome WebViewer::on_datagram(std::span<const std::uint8_t> datagram, std::int64_t now_us) {
  frame_lines_.clear();
  return after_call(player_.on_datagram(datagram, now_us));
}

WebViewer::Outcome WebViewer::on_tick(std::int64_t now_us) {
  frame_lines_.clear();
  return after_call(player_.on_tick(now_us));
}

WebViewer::Outcome WebViewer::after_call(Outcome out) {
  if (!frame_lines_.empty()) {
    positions_ = player_.deformed();
    compute_vertex_normals(positions_, head_.triangles, normals_);
  }
  return out;
}

Result<void> WebViewer::on_session(const StreamSession&, const PinholeCamera& camera) {
  framing_.emplace(head_, camera);
  neutral_jpeg_.clear();
  neutral_.reset();
  texture_.reset();
  return {};
}

void WebViewer::on_frame(const PlayedFrame& f) {
  latest_ts_ = f.frame.timestamp;
  latest_hash_ = f.state_hash;
  latest_key_ = f.key;
  frame_lines_.push_back(last_frame_json());
}

void WebViewer::on_neutral_frame(const protocol::Calibration& c) {
  if (c.jpeg.empty() || !c.neutral.core_complete()) return;
  neutral_jpeg_ = c.jpeg;
  neutral_ = c;
  neutral_->jpeg.clear();
}

Result<void> WebViewer::set_neutral_pixels(std::span<const std::uint8_t> rgba, int width, int height) {
  const auto& camera = player_.camera();
  if (!neutral_ || !camera) return make_error(ErrorCode::invalid_argument, "no neutral frame in this session");
  if (width != camera->width() || height != camera->height() ||
      rgba.size() != std::size_t(width) * std::size_t(height) * 4)
    return make_error(ErrorCode::invalid_argument, "the neutral frame's size is not the camera's");
  auto pose = solve_pose_refined(*camera, neutral_->neutral, face_.neutral_feature_points());
  if (!pose) return pose.error();
  auto t = frame_texture(
      head_, *camera, pose->pose,
      [&](int x, int y) {
        const std::uint8_t* p = &rgba[4 * (std::size_t(y) * std::size_t(width) + std::size_t(x))];
        return std::array<std::uint8_t, 3>{p[0], p[1], p[2]};
      },
      has_eyes(player_.session().profile));
  if (!t) return t.error();
  texture_ = std::move(*t);
  return {};
}

HeadPose WebViewer::view_pose(bool framed, double dt_s) {
  const auto& latest = player_.latest();
  if (!latest) return HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600));
  if (!framed || !framing_) return latest->pose;
  return framing_->frame(latest->pose, dt_s);
}

std::string WebViewer::last_frame_json() const {
  const auto& latest = player_.latest();
  if (!latest) return "{}";
  double yaw, pitch, roll;
  latest->pose.to_euler_deg(yaw, pitch, roll);
  nlohmann::json params;
  for (const auto& row : param_table()) params[std::string(row.name)] = latest->params[row.id];
  return nlohmann::json{{"kind", "params"},
                        {"ts90k", latest_ts_},
                        {"state_hash", latest_hash_},
                        {"key", latest_key_},
                        {"pose", {{"yaw", yaw}, {"pitch", pitch}, {"roll", roll}}},
                        {"params", params}}
      .dump();
}

std::string WebViewer::summary_json() const {
  const protocol::SequenceTracker none;
  const auto& seq = player_.sequence() ? *player_.sequence() : none;
  const StreamCounters& n = player_.counters();
  return nlohmann::json{{"kind", "summary"},
                        {"datagrams", n.datagrams},
                        {"rejected", n.rejected},
                        {"descriptions", n.descriptions},
                        {"sessions", n.sessions},
                        {"decoded", n.decoded},
                        {"key_frames", n.key_frames},
                        {"undecodable", n.undecodable},
                        {"too_late", n.too_late},
                        {"gaps", n.gaps},
                        {"lost", std::max<std::int64_t>(0, seq.lost())},
                        {"neutral_frames", n.neutral_frames},
                        {"textured", texture_.has_value()}}
      .dump();
}

}  // namespace mbasic::decoder::web
