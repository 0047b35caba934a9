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

Result<std::unique_ptr<Playout>> Playout::create(const DecoderOptions& o, std::optional<protocol::Key> psk,
                                                 int& exit_code) {
  const DaemonOptions& d = o.daemon;
  auto head = load_head_option(o.head_mesh, o.head_annotation);
  if (!head) return exit_code = 4, head.error();
  StreamSettings settings;
  settings.playout_delay_us = static_cast<std::int64_t>(d.playout_delay_ms * 1000);
  settings.in_band = d.in_band;
  settings.psk = std::move(psk);
  settings.pace_joined_frames = true;  // a joined datagram's frames shown at their capture times
  auto p = std::unique_ptr<Playout>(new Playout(o, std::move(*head), std::move(settings)));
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

Result<void> Playout::start_session(const StreamSession& session, int& exit_code) {
  failure_.reset();
  if (auto ok = player_.start_session(session); !ok) {
    exit_code = failure_ ? failure_->first : 11;  // the display's failure, or the camera
    return ok.error();
  }
  return {};
}

Result<void> Playout::on_session(const StreamSession& session, const PinholeCamera& camera) {
  int code = 0;
  if (auto ok = prepare_display(session.calibration, camera, code); !ok) {
    failure_ = std::pair{code, ok.error()};
    return ok.error();
  }
  return {};
}

Result<void> Playout::prepare_display(const protocol::Calibration& c, const PinholeCamera& camera, int& exit_code) {
  if (!gl_) return {};
  if (!renderer_ || !renderer_->set_camera(camera)) {
    auto r = make_session_renderer(head_, camera, mode_, o_.daemon.msaa);
    if (!r) return exit_code = 5, r.error();
    renderer_ = std::move(*r);
  }
  framing_.reset();
  if (o_.daemon.view == "framed") framing_.emplace(head_, camera);
  // The speaker's own face: the encoder's neutral frame, posed from its neutral points.
  textured_ = false;
  apply_neutral_frame(c, camera);
  const DaemonOptions& d = o_.daemon;
  if (!d.video.empty() && !video_.isOpened()) {
    const bool avi = d.video.size() > 4 && d.video.substr(d.video.size() - 4) == ".avi";
    video_.open(d.video,
                avi ? cv::VideoWriter::fourcc('M', 'J', 'P', 'G') : cv::VideoWriter::fourcc('m', 'p', '4', 'v'), d.fps,
                cv::Size(c.width, c.height));
    if (!video_.isOpened())
      return exit_code = 6, make_error(ErrorCode::io_error, "cannot open the video file " + d.video);
  }
  return {};
}

void Playout::on_neutral_frame(const protocol::Calibration& c) {
  if (player_.camera()) apply_neutral_frame(c, *player_.camera());
}

void Playout::apply_neutral_frame(const protocol::Calibration& c, const PinholeCamera& camera) {
  if (!gl_ || !renderer_ || textured_ || c.jpeg.empty() || !c.neutral.core_complete()) return;
  const cv::Mat frame = cv::imdecode(c.jpeg, cv::IMREAD_COLOR);
  auto pose = frame.empty() ? Result<PoseResult>(make_error(ErrorCode::io_error, "the neutral frame does not decode"))
                            : solve_pose_refined(camera, c.neutral, face_.neutral_feature_points());
  if (pose && renderer_->set_texture(frame, camera, pose->pose, has_eyes(player_.session().profile))) textured_ = true;
}

void Playout::on_undecodable(const Error&, bool frames_played) {
  ++concealed_;
  if (!frames_played) render_now(false);  // the held face for this frame
}

void Playout::on_frame(const PlayedFrame& f) {
  latest_ts_ = f.frame.timestamp;
  latest_ready_us_ = steady_now_us();
  // The face first, the log after it: the line is not on the way to the screen.
  render_now(true);
  if (params_out_) {
    nlohmann::json j = {{"kind", "params"},
                        {"ts90k", f.frame.timestamp},
                        {"recv_us", f.arrival_us},
                        {"ready_us", latest_ready_us_},
                        {"state_hash", f.state_hash},
                        {"key", f.key},
                        {"pose", pose_json(f.reconstruction.pose)},
                        {"params", params_json(f.reconstruction.params)},
                        {"points", to_json(f.frame.points, "")["points"]}};
    if (const auto& g = f.reconstruction.gaze) j["gaze"] = {{"yaw", g->yaw_deg}, {"pitch", g->pitch_deg}};
    params_out_ << j.dump() << "\n";
  }
}

void Playout::render_held() {
  if (!player_.latest() || !renderer_) return;
  ++concealed_;
  render_now(false);
}

void Playout::render_now(bool fresh) {
  if (!renderer_ || !player_.latest()) return;
  const Reconstruction& latest = *player_.latest();
  // Textured needs the speaker's frame; without one, phong.
  const RenderMode mode = mode_ == RenderMode::textured && !textured_ ? kTexturedFallback : mode_;
  // The pixels come back only when something stores them; a window blits the FBO itself.
  RenderOptions ro{mode, false, false};
  ro.read_back = video_.isOpened() || !o_.daemon.frames_dir.empty();
  // The framed view follows the head's drift over time: dt from the previous render.
  HeadPose view = latest.pose;
  if (framing_) {
    const auto now = std::chrono::steady_clock::now();
    const double dt = last_render_ == std::chrono::steady_clock::time_point{}
                          ? -1.0
                          : std::chrono::duration<double>(now - last_render_).count();
    view = framing_->frame(latest.pose, dt);
  }
  auto image = renderer_->render(player_.deformed(), view, ro);
  if (!image) return;
  if (window_) {
    int w = 0, h = 0;
    window_->framebuffer_size(w, h);
    renderer_->blit_to_window(w, h);
    window_->swap_and_poll();
  }
  // Shown (a window) or read back: storing the frame below is not the display's latency.
  const auto rendered_us = steady_now_us();
  last_render_ = std::chrono::steady_clock::now();
  ++rendered_;
  const DaemonOptions& d = o_.daemon;
  if (video_.isOpened()) video_.write(*image);
  if (!d.frames_dir.empty() && (rendered_ - 1) % static_cast<std::uint64_t>(d.save_every) == 0) {
    char name[64];
    std::snprintf(name, sizeof name, "/frame_%06llu.png", static_cast<unsigned long long>(rendered_ - 1));
    cv::imwrite(d.frames_dir + name, *image);
  }
  if (params_out_)
    params_out_ << nlohmann::json{{"kind", "render"},
                                  {"ts90k", latest_ts_},
                                  {"params_ready_us", latest_ready_us_},
                                  {"rendered_us", rendered_us},
                                  {"fresh", fresh}}
                       .dump()
                << "\n";
}

bool Playout::poll_window() {
  if (!window_) return false;
  if (!renderer_ || rendered_ == 0) window_->swap_and_poll();  // events before the session's first frame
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
  const auto& seq = player_.sequence() ? *player_.sequence() : none;
  const StreamCounters& n = player_.counters();
  return {{"kind", "summary"},
          {"datagrams", n.datagrams},
          {"decoded", n.decoded},
          {"rendered", rendered_},
          {"concealed", concealed_},
          {"rejected", n.rejected},
          {"descriptions", n.descriptions},
          {"neutral_frames", n.neutral_frames},
          {"textured", textured_},
          {"undecodable", n.undecodable},
          {"too_late", n.too_late},
          {"lost", std::max<std::int64_t>(0, seq.lost())},
          {"late", seq.late()},
          {"duplicate", seq.duplicates() + n.replayed},
          {"auth_failures", player_.auth_failures()},
          {"payload_bytes", n.payload_bytes},
          {"wire_bytes", n.wire_bytes}};
}

void Playout::write_summary() {
  if (params_out_) params_out_ << summary().dump() << "\n";
  params_out_.flush();
}

}  // namespace mbasic::decoder
