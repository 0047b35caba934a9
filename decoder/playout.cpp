#include "playout.hpp"

#include <cstdio>
#include <filesystem>

#include <opencv2/imgcodecs.hpp>

#include "mbasic/decoder/pose.hpp"

namespace mbasic::decoder {
namespace {

nlohmann::json pose_json(const HeadPose& pose) {
  double yaw, pitch, roll;
  pose.to_euler_deg(yaw, pitch, roll);
  const auto& t = pose.head_to_camera.translation;
  return {{"yaw", yaw}, {"pitch", pitch}, {"roll", roll}, {"x", t.x}, {"y", t.y}, {"z", t.z}};
}

// What textured mode draws before the speaker's frame has come.
constexpr RenderMode kTexturedFallback = RenderMode::phong;

nlohmann::json params_json(const SynthesisParams& p) {
  nlohmann::json j;
  for (const auto& row : param_table()) j[std::string(row.name)] = p[row.id];
  return j;
}

// A renderer for the camera, warmed up in the modes the playout draws: its own, and
// phong (textured falls back to it without the speaker's frame; textured is warmed on a
// grey stand-in frame, which is never shown: the session's own frame replaces it).
Result<std::unique_ptr<HeadRenderer>> make_session_renderer(const HeadModel& head, const PinholeCamera& camera,
                                                            RenderMode mode, int msaa) {
  auto r = HeadRenderer::create(head, camera, msaa);
  if (!r) return r.error();
  if (auto w = (*r)->warm_up(kTexturedFallback); !w) return w.error();
  if (mode == RenderMode::textured) {
    const cv::Mat grey(camera.height(), camera.width(), CV_8UC3, cv::Scalar(128, 128, 128));
    if (auto t = (*r)->set_texture(grey, camera, HeadPose::from_euler_deg(0, 0, 0, Vec3(0, 0, 600))); !t)
      return t.error();
  }
  if (mode != kTexturedFallback)
    if (auto w = (*r)->warm_up(mode); !w) return w.error();
  return r;
}

}  // namespace

std::int64_t steady_now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

Result<std::unique_ptr<Playout>> Playout::create(const DecoderOptions& o, int& exit_code) {
  const DaemonOptions& d = o.daemon;
  auto head = load_head_option(o.head_mesh, o.head_annotation);
  if (!head) return exit_code = 4, head.error();
  auto p = std::unique_ptr<Playout>(new Playout(o, std::move(*head)));
  auto mode = render_mode_from_name(d.mode);
  if (!mode) return exit_code = 2, mode.error();
  p->mode_ = *mode;
  if (d.render == "offscreen") {
    auto g = create_headless_context();
    if (!g) return exit_code = 5, g.error();
    p->gl_ = std::move(*g);
  } else if (d.render == "window") {
    auto w = create_window_context(640, 480, "mbasic-decoder: waiting for the encoder");
    if (!w) return exit_code = 5, w.error();
    p->window_ = w->get();
    p->gl_ = std::move(*w);
    p->window_->on_key = [win = p->window_](int key) {
      if (key == 'Q' || key == 256) win->request_close();  // q or Esc
    };
  }
  if (p->gl_) {
    // The renderer before any session, for the usual 640x480 (a session of that size keeps
    // it, with its own intrinsics): its creation (about 20 ms: shaders, the paint texture) and
    // each mode's first draw (15-20 ms: llvmpipe compiles its shader variants) would otherwise
    // delay the session's first frames, which are already on the wire.
    auto r = make_session_renderer(p->head_, PinholeCamera::create(800.0, 640, 480).value(), p->mode_, d.msaa);
    if (!r) return exit_code = 5, r.error();
    p->renderer_ = std::move(*r);
  }
  if (!d.params_out.empty()) {
    p->params_out_.open(d.params_out);
    if (!p->params_out_) return exit_code = 6, make_error(ErrorCode::io_error, "cannot write " + d.params_out);
  }
  if (!d.frames_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(d.frames_dir, ec);
    if (ec) return exit_code = 6, make_error(ErrorCode::io_error, "cannot create " + d.frames_dir);
  }
  return p;
}

Result<void> Playout::start_session(std::uint32_t ssrc, std::uint8_t payload_type, PointProfile profile,
                                    const protocol::Calibration& c, std::optional<protocol::Key> media_key,
                                    int& exit_code, std::size_t tag_bytes) {
  auto cam = PinholeCamera::create(c.fx, c.fy, c.cx, c.cy, c.width, c.height);
  if (!cam)
    return exit_code = 11,
           make_error(cam.error().code, "the encoder's calibration is unusable: " + cam.error().message);
  camera_ = *cam;
  opener_.emplace(media_key, ssrc, payload_type, tag_bytes);
  carousel_.reset();
  ssrc_ = ssrc;
  jitter_.reset(static_cast<std::int64_t>(o_.daemon.playout_delay_ms * 1000));
  frame_decoder_ = protocol::FrameDecoder{protocol::CodecLimits{}, profile};
  pipeline_.emplace(face_, *camera_);
  last_frame_ts_.reset();
  frame_time_s_ = 0;
  // The analyzer's neutral face: its constant differences from the model are not expression.
  if (c.neutral.core_complete()) (void)pipeline_->calibrate(c.neutral);
  latest_.reset();
  if (gl_) {
    if (!renderer_ || !renderer_->set_camera(*camera_)) {
      auto r = make_session_renderer(head_, *camera_, mode_, o_.daemon.msaa);
      if (!r) return exit_code = 5, r.error();
      renderer_ = std::move(*r);
    }
    framing_.reset();
    if (o_.daemon.view == "framed") framing_.emplace(head_, *camera_);
    // The speaker's own face: the encoder's neutral frame, posed from its neutral points.
    textured_ = false;
    apply_neutral_frame(c);
    const DaemonOptions& d = o_.daemon;
    if (!d.video.empty() && !video_.isOpened()) {
      const bool avi = d.video.size() > 4 && d.video.substr(d.video.size() - 4) == ".avi";
      video_.open(d.video,
                  avi ? cv::VideoWriter::fourcc('M', 'J', 'P', 'G') : cv::VideoWriter::fourcc('m', 'p', '4', 'v'),
                  d.fps, cv::Size(c.width, c.height));
      if (!video_.isOpened())
        return exit_code = 6, make_error(ErrorCode::io_error, "cannot open the video file " + d.video);
    }
  }
  return {};
}

namespace {
// The worse of two outcomes of one call, for the caller's key-frame request.
Playout::Outcome worse(Playout::Outcome a, Playout::Outcome b) {
  using O = Playout::Outcome;
  for (O o : {O::need_key_frame, O::rejected, O::concealed, O::decoded, O::buffered, O::dropped})
    if (a == o || b == o) return o;
  return a;
}
}  // namespace

Playout::Outcome Playout::on_datagram(std::span<const std::uint8_t> datagram, std::int64_t recv_us) {
  ++n_.datagrams;
  if (!opener_) {  // before the session: nothing can be checked yet
    constexpr std::size_t kEarlyHeld = 64;
    if (early_.size() < kEarlyHeld) {
      early_.push_back({std::vector<std::uint8_t>(datagram.begin(), datagram.end()), recv_us});
      return Outcome::buffered;
    }
    return Outcome::dropped;
  }
  return accept(datagram, recv_us);
}

Playout::Outcome Playout::release_early() {
  Outcome out = Outcome::buffered;
  std::vector<Early> held = std::move(early_);
  early_.clear();
  if (!opener_) return Outcome::dropped;
  for (const Early& e : held) out = worse(out, accept(e.bytes, e.arrival_us));
  return out;
}

Playout::Outcome Playout::accept(std::span<const std::uint8_t> datagram, std::int64_t recv_us) {
  auto packet = opener_->open(datagram);
  if (!packet) {
    // A replay of a packet already accepted is the network duplicating it (or someone
    // replaying it): refused either way, counted apart from forged or malformed ones.
    if (packet.error().code == ErrorCode::replayed) ++n_.replayed;
    else ++n_.rejected;
    return packet.error().code == ErrorCode::replayed ? Outcome::dropped : Outcome::rejected;
  }
  using V = protocol::SequenceTracker::Verdict;
  if (packet->verdict == V::duplicate || packet->verdict == V::too_old) return Outcome::dropped;
  const std::uint64_t ext = packet->extended_sequence;
  if (!jitter_.push(ext, Waiting{std::move(*packet), datagram.size()}, recv_us)) {
    ++n_.too_late;  // its turn passed: the frames after it were decoded without it
    return Outcome::dropped;
  }
  return drain(recv_us, false);
}

Playout::Outcome Playout::on_tick(std::int64_t now_us) {
  return worse(release_queued(now_us, false), drain(now_us, false));
}
Playout::Outcome Playout::flush() {
  const Outcome out = drain(0, true);
  return worse(out, release_queued(0, true));
}

Playout::Outcome Playout::release_queued(std::int64_t now_us, bool all) {
  Outcome out = Outcome::buffered;
  while (!queued_.empty() && (all || queued_.front().due_us <= now_us)) {
    const Queued q = std::move(queued_.front());
    queued_.pop_front();
    out = worse(out, present(q));
  }
  return out;
}

Playout::Outcome Playout::drain(std::int64_t now_us, bool all) {
  Outcome out = Outcome::buffered;
  // In order: at once. After a gap: once the first waiter waited the playout delay (or the
  // buffer is full), on without the missing packets.
  while (auto r = jitter_.pop(now_us, all)) {
    // Going on past missing datagrams: whatever they held is lost, and version 2's 2-bit
    // frame number cannot tell a gap of 4 frames from none (docs/protocol.md 4.1: RTP's
    // numbers catch it, here), so the next predicted frame waits for a key frame.
    if (r->after_gap) frame_decoder_.note_loss();
    out = worse(out, process(r->item.packet, r->item.bytes, r->arrival_us));
  }
  return out;
}

void Playout::apply_neutral_frame(const protocol::Calibration& c) {
  if (!gl_ || !renderer_ || !camera_ || textured_ || c.jpeg.empty() || !c.neutral.core_complete()) return;
  const cv::Mat frame = cv::imdecode(c.jpeg, cv::IMREAD_COLOR);
  auto pose = frame.empty() ? Result<PoseResult>(make_error(ErrorCode::io_error, "the neutral frame does not decode"))
                            : solve_pose_refined(*camera_, c.neutral, face_.neutral_feature_points());
  if (pose && renderer_->set_texture(frame, *camera_, pose->pose)) textured_ = true;
}

Playout::Outcome Playout::process(const protocol::OpenedPacket& packet, std::size_t datagram_bytes,
                                  std::int64_t recv_us) {
  n_.wire_bytes += datagram_bytes;
  if (packet.description) {
    // The stream describing itself (for viewers with no control channel): the session's
    // description this session already has; the neutral frame's carousel gives the texture
    // once whole. Its sequence number keeps the count of losses right either way.
    ++n_.descriptions;
    auto neutral = protocol::add_carousel_fragment(carousel_, packet.payload);
    if (!neutral) {
      ++n_.rejected;
      return Outcome::rejected;
    }
    if (*neutral) {
      ++n_.neutral_frames;
      apply_neutral_frame(**neutral);
    }
    return Outcome::buffered;
  }
  n_.payload_bytes += packet.payload.size();
  // What an earlier datagram still holds plays first: its frames are older.
  Outcome out = release_queued(0, true);
  auto decoded = frame_decoder_.decode_frames(packet.payload);
  for (std::size_t i = 0; i < decoded.frames.size(); ++i) {
    Queued q{decoded.frames[i], decoded.state_hashes[i], decoded.types[i] == protocol::FrameType::key, recv_us,
             recv_us};
    if (i == 0) {
      out = worse(out, present(q));
      continue;
    }
    // Its capture time after the datagram's first frame (a difference: the clock wraps).
    const auto dt = static_cast<std::int32_t>(q.frame.timestamp - decoded.frames[0].timestamp);
    q.due_us = recv_us + std::max<std::int64_t>(0, std::int64_t{dt} * 1000000 / protocol::kRtpClockHz);
    queued_.push_back(std::move(q));
  }
  if (decoded.error) {
    ++n_.undecodable;
    ++n_.concealed;
    if (decoded.frames.empty()) render_now(false);  // the held face for this frame
    return worse(out,
                 decoded.error->code == ErrorCode::missing_reference ? Outcome::need_key_frame : Outcome::rejected);
  }
  return out;
}

Playout::Outcome Playout::present(const Queued& q) {
  const protocol::Frame& frame = q.frame;
  // The capture time for the reconstruction's state, from the 90 kHz timestamps' differences
  // (the 32-bit clock wraps every 13 hours; a difference does not).
  if (last_frame_ts_)
    frame_time_s_ += static_cast<std::int32_t>(frame.timestamp - *last_frame_ts_) / double(protocol::kRtpClockHz);
  last_frame_ts_ = frame.timestamp;
  auto rec = pipeline_->update(frame.points, frame_time_s_);
  if (!rec) return Outcome::concealed;  // too few points this frame: the last reconstruction stays
  ++n_.decoded;
  latest_ = *rec;
  latest_ts_ = frame.timestamp;
  latest_ready_us_ = steady_now_us();
  // The face first, the log after it: the line is not on the way to the screen.
  render_now(true);
  if (params_out_) {
    const nlohmann::json j = {{"kind", "params"},
                              {"ts90k", frame.timestamp},
                              {"recv_us", q.recv_us},
                              {"ready_us", latest_ready_us_},
                              {"state_hash", q.state_hash},
                              {"key", q.key},
                              {"pose", pose_json(rec->pose)},
                              {"params", params_json(rec->params)},
                              {"points", to_json(frame.points, "")["points"]}};
    params_out_ << j.dump() << "\n";
  }
  return Outcome::decoded;
}

void Playout::render_held() {
  if (!latest_ || !renderer_) return;
  ++n_.concealed;
  render_now(false);
}

void Playout::render_now(bool fresh) {
  if (!renderer_ || !latest_) return;
  face_.deform(latest_->params, positions_);
  // Textured needs the speaker's frame; without one, phong.
  const RenderMode mode = mode_ == RenderMode::textured && !textured_ ? kTexturedFallback : mode_;
  // The pixels come back only when something stores them; a window blits the FBO itself.
  RenderOptions ro{mode, false, false};
  ro.read_back = video_.isOpened() || !o_.daemon.frames_dir.empty();
  // The framed view follows the head's drift over time: dt from the previous render.
  HeadPose view = latest_->pose;
  if (framing_) {
    const auto now = std::chrono::steady_clock::now();
    const double dt = last_render_ == std::chrono::steady_clock::time_point{}
                          ? -1.0
                          : std::chrono::duration<double>(now - last_render_).count();
    view = framing_->frame(latest_->pose, dt);
  }
  auto image = renderer_->render(positions_, view, ro);
  if (!image) return;
  last_render_ = std::chrono::steady_clock::now();
  ++n_.rendered;
  const DaemonOptions& d = o_.daemon;
  if (video_.isOpened()) video_.write(*image);
  if (window_) {
    int w = 0, h = 0;
    window_->framebuffer_size(w, h);
    renderer_->blit_to_window(w, h);
    window_->swap_and_poll();
  }
  if (!d.frames_dir.empty() && (n_.rendered - 1) % static_cast<std::uint64_t>(d.save_every) == 0) {
    char name[64];
    std::snprintf(name, sizeof name, "/frame_%06llu.png", static_cast<unsigned long long>(n_.rendered - 1));
    cv::imwrite(d.frames_dir + name, *image);
  }
  if (params_out_)
    params_out_ << nlohmann::json{{"kind", "render"},
                                  {"ts90k", latest_ts_},
                                  {"params_ready_us", latest_ready_us_},
                                  {"rendered_us", steady_now_us()},
                                  {"fresh", fresh}}
                       .dump()
                << "\n";
}

bool Playout::poll_window() {
  if (!window_) return false;
  if (!renderer_ || n_.rendered == 0) window_->swap_and_poll();  // events before the session's first frame
  else if (std::chrono::steady_clock::now() - last_render_ > std::chrono::milliseconds(100)) {
    int w = 0, h = 0;
    window_->framebuffer_size(w, h);
    renderer_->blit_to_window(w, h);  // keep the window drawn while the stream is quiet
    window_->swap_and_poll();
  }
  return window_->should_close();
}

nlohmann::json Playout::summary() const {
  const protocol::SequenceTracker none;
  const auto& seq = opener_ ? opener_->sequence() : none;
  return {{"kind", "summary"},
          {"datagrams", n_.datagrams},
          {"decoded", n_.decoded},
          {"rendered", n_.rendered},
          {"concealed", n_.concealed},
          {"rejected", n_.rejected},
          {"descriptions", n_.descriptions},
          {"neutral_frames", n_.neutral_frames},
          {"textured", textured_},
          {"undecodable", n_.undecodable},
          {"too_late", n_.too_late},
          {"lost", std::max<std::int64_t>(0, seq.lost())},
          {"late", seq.late()},
          {"duplicate", seq.duplicates() + n_.replayed},
          {"auth_failures", opener_ ? opener_->auth_failures() : 0},
          {"payload_bytes", n_.payload_bytes},
          {"wire_bytes", n_.wire_bytes}};
}

void Playout::write_summary() {
  if (params_out_) params_out_ << summary().dump() << "\n";
  params_out_.flush();
}

}  // namespace mbasic::decoder
