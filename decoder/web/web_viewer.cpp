#include "web_viewer.hpp"

#include <algorithm>
#include <set>
#include <utility>

#include <nlohmann/json.hpp>

#include "mbasic/decoder/pose.hpp"
#include "web_head.hpp"

namespace mbasic::decoder::web {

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

void WebViewer::set_key(std::optional<protocol::Key> psk) {
  psk_ = psk;
  opener_.reset();
  assembler_.reset();
}

namespace {
// The more telling of two outcomes of one call (the order of web_viewer.hpp's comment).
WebViewer::Outcome telling(WebViewer::Outcome a, WebViewer::Outcome b) {
  using O = WebViewer::Outcome;
  for (O o : {O::session, O::neutral_frame, O::decoded, O::undecodable, O::described, O::rejected, O::dropped, O::held})
    if (a == o || b == o) return o;
  return a;
}
}  // namespace

WebViewer::Outcome WebViewer::on_datagram(std::span<const std::uint8_t> datagram, std::int64_t now_us) {
  frame_lines_.clear();
  ++n_.datagrams;
  const auto header = protocol::parse_rtp_header(datagram);
  if (!header) {
    ++n_.rejected;
    return Outcome::rejected;
  }
  const bool description = header->payload_type == protocol::kDescriptionPayloadType;
  // Before a session, and for a description of another stream (the encoder restarted): the
  // description. The session's own datagrams go to its opener.
  if (!opener_ || (description && header->ssrc != ssrc_)) {
    if (!description) return Outcome::waiting;  // cannot be checked before the description
    return describe(datagram, *header);
  }
  auto packet = opener_->open(datagram);
  if (!packet) {
    ++n_.rejected;
    return Outcome::rejected;
  }
  using V = protocol::SequenceTracker::Verdict;
  if (packet->verdict == V::duplicate || packet->verdict == V::too_old) return Outcome::dropped;
  const std::uint64_t ext = packet->extended_sequence;
  if (!reorder_.push(ext, std::move(*packet), now_us)) {
    ++n_.too_late;  // its turn passed: the frames after it were played already
    return telling(Outcome::dropped, release(now_us));
  }
  return telling(Outcome::held, release(now_us));
}

WebViewer::Outcome WebViewer::on_tick(std::int64_t now_us) {
  frame_lines_.clear();
  return opener_ ? release(now_us) : Outcome::waiting;
}

WebViewer::Outcome WebViewer::release(std::int64_t now_us) {
  Outcome out = Outcome::held;
  while (auto r = reorder_.pop(now_us)) {
    // A gap given up: what it held is lost, and version 2's 2-bit frame number cannot tell a
    // gap of 4 frames from none (docs/protocol.md 4.1), so the next predicted frame waits for a key.
    if (r->after_gap) {
      ++n_.gaps;
      decoder_.note_loss();
    }
    out = telling(out, play(r->item));
  }
  return out;
}

WebViewer::Outcome WebViewer::describe(std::span<const std::uint8_t> datagram, const protocol::RtpHeader& header) {
  auto opened = protocol::open_description(datagram, psk_);
  if (!opened) {
    ++n_.rejected;
    return Outcome::rejected;
  }
  auto whole = assembler_.add(opened->fragment);
  if (!whole) {
    ++n_.rejected;
    return Outcome::rejected;
  }
  ++n_.descriptions;
  if (!*whole || (*whole)->kind != protocol::DescriptionKind::session) return Outcome::waiting;
  auto described = protocol::parse_description((*whole)->bytes);
  if (!described || described->params.ssrc != header.ssrc || described->params.secure != psk_.has_value()) {
    ++n_.rejected;
    return Outcome::rejected;
  }
  const auto& p = described->params;
  const auto& c = described->calibration;
  auto cam = PinholeCamera::create(c.fx, c.fy, c.cx, c.cy, c.width, c.height);
  if (!cam) {
    ++n_.rejected;
    return Outcome::rejected;
  }
  camera_ = *cam;
  ssrc_ = p.ssrc;
  opener_.emplace(opened->media_key, p.ssrc, p.payload_type, p.tag_bytes);
  // Its next datagram is the stream's next: a place even past the first sequence cycle.
  opener_->set_stream_position(opened->extended_sequence + 1);
  decoder_ = protocol::FrameDecoder{protocol::CodecLimits{}, p.profile};
  pipeline_.emplace(face_, *camera_);
  // The analyzer's neutral face: its constant differences from the model are not expression.
  if (c.neutral.core_complete()) (void)pipeline_->calibrate(c.neutral);
  framing_.emplace(head_, *camera_);
  reorder_.reset(playout_delay_us_);
  reorder_.start_at(opened->extended_sequence + 1);
  last_ts_.reset();
  time_s_ = 0;
  latest_.reset();
  carousel_.reset();
  neutral_jpeg_.clear();
  neutral_.reset();
  texture_.reset();
  assembler_.reset();
  ++n_.sessions;
  return Outcome::session;
}

WebViewer::Outcome WebViewer::play(const protocol::OpenedPacket& packet) {
  if (packet.description) {
    ++n_.descriptions;
    auto neutral = protocol::add_carousel_fragment(carousel_, packet.payload);
    if (!neutral) {
      ++n_.rejected;
      return Outcome::rejected;
    }
    if (!*neutral) return Outcome::described;
    ++n_.neutral_frames;
    neutral_frame(**neutral);
    return Outcome::neutral_frame;
  }
  auto decoded = decoder_.decode_frames(packet.payload);
  Outcome out = Outcome::dropped;
  for (std::size_t i = 0; i < decoded.frames.size(); ++i) {
    const protocol::Frame& frame = decoded.frames[i];
    // The capture time from the 90 kHz timestamps' differences (the clock wraps; they do not).
    if (last_ts_) time_s_ += static_cast<std::int32_t>(frame.timestamp - *last_ts_) / double(protocol::kRtpClockHz);
    last_ts_ = frame.timestamp;
    auto rec = pipeline_->update(frame.points, time_s_);
    if (!rec) continue;  // too few points this frame: the last reconstruction stays
    ++n_.decoded;
    const bool key = decoded.types[i] == protocol::FrameType::key;
    n_.key_frames += key;
    latest_ = *rec;
    latest_ts_ = frame.timestamp;
    latest_hash_ = decoded.state_hashes[i];
    latest_key_ = key;
    frame_lines_.push_back(last_frame_json());
    out = Outcome::decoded;
  }
  if (out == Outcome::decoded) {
    face_.deform(latest_->params, positions_);
    compute_vertex_normals(positions_, head_.triangles, normals_);
  }
  if (decoded.error) {
    ++n_.undecodable;
    return out == Outcome::decoded ? out : Outcome::undecodable;
  }
  return out;
}

void WebViewer::neutral_frame(const protocol::Calibration& c) {
  if (c.jpeg.empty() || !c.neutral.core_complete()) return;
  neutral_jpeg_ = c.jpeg;
  neutral_ = c;
  neutral_->jpeg.clear();
}

Result<void> WebViewer::set_neutral_pixels(std::span<const std::uint8_t> rgba, int width, int height) {
  if (!neutral_ || !camera_) return make_error(ErrorCode::invalid_argument, "no neutral frame in this session");
  if (width != camera_->width() || height != camera_->height() ||
      rgba.size() != std::size_t(width) * std::size_t(height) * 4)
    return make_error(ErrorCode::invalid_argument, "the neutral frame's size is not the camera's");
  auto pose = solve_pose_refined(*camera_, neutral_->neutral, face_.neutral_feature_points());
  if (!pose) return pose.error();
  auto t = frame_texture(head_, *camera_, pose->pose, [&](int x, int y) {
    const std::uint8_t* p = &rgba[4 * (std::size_t(y) * std::size_t(width) + std::size_t(x))];
    return std::array<std::uint8_t, 3>{p[0], p[1], p[2]};
  });
  if (!t) return t.error();
  texture_ = std::move(*t);
  return {};
}

HeadPose WebViewer::view_pose(bool framed, double dt_s) {
  if (!latest_) return HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600));
  if (!framed || !framing_) return latest_->pose;
  return framing_->frame(latest_->pose, dt_s);
}

std::string WebViewer::last_frame_json() const {
  if (!latest_) return "{}";
  double yaw, pitch, roll;
  latest_->pose.to_euler_deg(yaw, pitch, roll);
  nlohmann::json params;
  for (const auto& row : param_table()) params[std::string(row.name)] = latest_->params[row.id];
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
  const auto& seq = opener_ ? opener_->sequence() : none;
  return nlohmann::json{{"kind", "summary"},
                        {"datagrams", n_.datagrams},
                        {"rejected", n_.rejected},
                        {"descriptions", n_.descriptions},
                        {"sessions", n_.sessions},
                        {"decoded", n_.decoded},
                        {"key_frames", n_.key_frames},
                        {"undecodable", n_.undecodable},
                        {"too_late", n_.too_late},
                        {"gaps", n_.gaps},
                        {"lost", std::max<std::int64_t>(0, seq.lost())},
                        {"neutral_frames", n_.neutral_frames},
                        {"textured", texture_.has_value()}}
      .dump();
}

}  // namespace mbasic::decoder::web
