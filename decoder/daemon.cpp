// mbasic-decoder's display pipeline: control connection -> UDP -> open (AEAD, sequence) ->
// codec -> pose + parameters -> render ticks. Thin glue over protocol/, protocol/transport/
// and decoder/; one thread, one io_context.
#include "daemon.hpp"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <boost/asio/signal_set.hpp>
#include <boost/asio/steady_timer.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "mbasic/common/face_model.hpp"
#include "mbasic/decoder.hpp"
#include "mbasic/decoder/reconstruction.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/address.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"

namespace mbasic::decoder {
namespace {

using Clock = std::chrono::steady_clock;
namespace asio = boost::asio;

std::int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now().time_since_epoch()).count();
}

int fail(const Error& e, int code) {
  std::fprintf(stderr, "mbasic-decoder: %s\n", e.message.c_str());
  return code;
}

nlohmann::json pose_json(const HeadPose& pose) {
  double yaw, pitch, roll;
  pose.to_euler_deg(yaw, pitch, roll);
  const auto& t = pose.head_to_camera.translation;
  return {{"yaw", yaw}, {"pitch", pitch}, {"roll", roll}, {"x", t.x}, {"y", t.y}, {"z", t.z}};
}

nlohmann::json params_json(const SynthesisParams& p) {
  nlohmann::json j;
  for (const auto& row : param_table()) j[std::string(row.name)] = p[row.id];
  return j;
}

struct Counters {
  std::uint64_t datagrams = 0, rejected = 0, replayed = 0, decoded = 0, rendered = 0, concealed = 0, undecodable = 0, key_requests = 0;
  std::uint64_t payload_bytes = 0, wire_bytes = 0;
};

}  // namespace

int run_display_pipeline(const DecoderOptions& o) {
  const DaemonOptions& d = o.daemon;
  auto server = transport::parse_endpoint(d.connect);
  if (!server) return fail(server.error(), 2);
  auto listen = transport::parse_endpoint(o.listen, true);
  if (!listen) return fail(listen.error(), 2);
  std::optional<protocol::Key> psk;
  if (!d.key_file.empty()) {
    auto k = protocol::load_key_file(d.key_file);
    if (!k) return fail(k.error(), 10);
    psk = *k;
  }
  if (auto ok = transport::check_security_policy(*server, psk.has_value(), d.insecure); !ok) return fail(ok.error(), 10);
  auto head = o.head_mesh.empty() ? load_default_head_model() : load_head_model(o.head_mesh, o.head_annotation);
  if (!head) return fail(head.error(), 4);
  const FaceModel face(*head);
  auto mode = render_mode_from_name(d.mode);
  if (!mode) return fail(mode.error(), 2);
  std::unique_ptr<GlContext> gl;
  if (d.render == "offscreen") {
    auto g = create_headless_context();
    if (!g) return fail(g.error(), 5);
    gl = std::move(*g);
  }
  std::ofstream params_out;
  if (!d.params_out.empty()) {
    params_out.open(d.params_out);
    if (!params_out) return fail(make_error(ErrorCode::io_error, "cannot write " + d.params_out), 6);
  }
  if (!d.frames_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(d.frames_dir, ec);
    if (ec) return fail(make_error(ErrorCode::io_error, "cannot create " + d.frames_dir), 6);
  }

  asio::io_context io;
  auto receiver = transport::MediaReceiver::open(io, *listen);
  if (!receiver) return fail(receiver.error(), 9);
  const std::uint16_t media_port =
      d.advertise_media_port ? static_cast<std::uint16_t>(d.advertise_media_port) : (*receiver)->local_endpoint().port;

  // Session state, set when the control channel is established.
  std::optional<protocol::PacketOpener> opener;
  protocol::FrameDecoder frame_decoder;
  std::optional<ReconstructionPipeline> pipeline;
  std::optional<PinholeCamera> camera;
  std::unique_ptr<HeadRenderer> renderer;
  cv::VideoWriter video;
  std::optional<Reconstruction> latest;
  std::uint32_t latest_ts = 0;
  std::int64_t latest_capture_ready_us = 0;
  Counters n;
  int exit_code = 0;
  bool stopping = false;
  Clock::time_point last_key_request{};
  std::vector<glm::vec3> positions;

  std::shared_ptr<transport::ControlClient> client;
  std::function<void()> render_now;
  const auto period = std::chrono::microseconds(static_cast<std::int64_t>(1e6 / d.fps));
  auto stop = [&](int code) {
    if (stopping) return;
    stopping = true;
    exit_code = code;
    (*receiver)->stop();
    if (client) client->close();
    io.stop();
  };

  transport::ControlClient::Callbacks cb;
  cb.on_established = [&](const protocol::SessionParams& p, const protocol::Calibration& c, std::optional<protocol::Key> key) {
    auto cam = PinholeCamera::create(c.fx, c.fy, c.cx, c.cy, c.width, c.height);
    if (!cam) {
      std::fprintf(stderr, "mbasic-decoder: the encoder's calibration is unusable: %s\n", cam.error().message.c_str());
      stop(11);
      return;
    }
    camera = *cam;
    opener.emplace(key, p.ssrc, p.payload_type);
    frame_decoder = protocol::FrameDecoder{};
    pipeline.emplace(face, *camera);
    latest.reset();
    if (gl) {
      auto r = HeadRenderer::create(*head, *camera);
      if (!r) {
        std::fprintf(stderr, "mbasic-decoder: %s\n", r.error().message.c_str());
        stop(5);
        return;
      }
      renderer = std::move(*r);
      if (!d.video.empty() && !video.isOpened()) {
        const bool avi = d.video.size() > 4 && d.video.substr(d.video.size() - 4) == ".avi";
        video.open(d.video, avi ? cv::VideoWriter::fourcc('M', 'J', 'P', 'G') : cv::VideoWriter::fourcc('m', 'p', '4', 'v'), d.fps,
                   cv::Size(c.width, c.height));
        if (!video.isOpened()) {
          std::fprintf(stderr, "mbasic-decoder: cannot open the video file %s\n", d.video.c_str());
          stop(6);
          return;
        }
      }
    }
    std::fprintf(stderr, "mbasic-decoder: session with %s established (ssrc %08x, %s, %ux%u)\n", d.connect.c_str(), p.ssrc,
                 key ? "authenticated" : "unauthenticated", c.width, c.height);
  };
  cb.on_closed = [&](const Error& why) {
    const bool normal = why.code == ErrorCode::end_of_stream || why.message.find("normal") != std::string::npos ||
                        why.message.find("shutting") != std::string::npos;
    std::fprintf(stderr, "mbasic-decoder: control channel closed: %s\n", why.message.c_str());
    stop(normal ? 0 : (why.code == ErrorCode::auth_failed ? 10 : (why.code == ErrorCode::unsupported ? 11 : 9)));
  };
  client = transport::ControlClient::connect(io, *server, psk, media_port, {}, cb);

  (*receiver)->start([&](std::span<const std::uint8_t> datagram, const transport::Endpoint&) {
    const std::int64_t recv_us = now_us();
    ++n.datagrams;
    if (!opener) return;  // before the session: nothing can be checked
    auto packet = opener->open(datagram);
    if (!packet) {
      // A replay of a packet already accepted is the network duplicating it (or someone
      // replaying it): refused either way, counted apart from forged or malformed ones.
      if (packet.error().code == ErrorCode::replayed) ++n.replayed;
      else ++n.rejected;
      return;
    }
    using V = protocol::SequenceTracker::Verdict;
    if (packet->verdict == V::duplicate || packet->verdict == V::too_old) return;
    n.wire_bytes += datagram.size();
    n.payload_bytes += packet->payload.size();
    auto frame = frame_decoder.decode(packet->payload);
    if (!frame) {
      ++n.undecodable;
      // A predicted frame whose reference we lack: ask for a key frame (again after two frame
      // periods if none came), and show the held face for this frame meanwhile.
      if (frame.error().code == ErrorCode::missing_reference && Clock::now() - last_key_request > period * 2) {
        last_key_request = Clock::now();
        ++n.key_requests;
        client->request_key_frame();
      }
      ++n.concealed;
      render_now();
      return;
    }
    auto rec = pipeline->update(frame->points);
    if (!rec) return;  // too few points this frame: the last reconstruction stays
    ++n.decoded;
    latest = *rec;
    latest_ts = frame->timestamp;
    const std::int64_t ready_us = now_us();
    latest_capture_ready_us = ready_us;
    if (params_out) {
      nlohmann::json j = {{"kind", "params"},
                          {"ts90k", frame->timestamp},
                          {"recv_us", recv_us},
                          {"ready_us", ready_us},
                          {"state_hash", frame_decoder.state_hash()},
                          {"key", packet->header.marker},
                          {"pose", pose_json(rec->pose)},
                          {"params", params_json(rec->params)},
                          {"points", to_json(frame->points, "")["points"]}};
      params_out << j.dump() << "\n";
    }
    render_now();
    if (d.frames > 0 && static_cast<long>(n.decoded) >= d.frames) stop(0);
  });

  // Rendering: at once when new parameters arrive (latency), and on a tick when none came
  // for 1.5 frame periods (concealment: the face holds still instead of the output freezing).
  asio::steady_timer tick(io);
  Clock::time_point last_render{};
  render_now = [&] {
    if (!renderer || !latest) return;
    face.deform(latest->params, positions);
    auto image = renderer->render(positions, latest->pose, {*mode, false, false});
    if (!image) return;
    last_render = Clock::now();
    ++n.rendered;
    if (video.isOpened()) video.write(*image);
    if (!d.frames_dir.empty() && (n.rendered - 1) % static_cast<std::uint64_t>(d.save_every) == 0) {
      char name[64];
      std::snprintf(name, sizeof name, "/frame_%06llu.png", static_cast<unsigned long long>(n.rendered - 1));
      cv::imwrite(d.frames_dir + name, *image);
    }
    if (params_out)
      params_out << nlohmann::json{{"kind", "render"}, {"ts90k", latest_ts}, {"params_ready_us", latest_capture_ready_us},
                                   {"rendered_us", now_us()}}
                        .dump()
                 << "\n";
  };
  std::function<void()> on_tick = [&] {
    tick.expires_after(period / 2);
    tick.async_wait([&](const boost::system::error_code& ec) {
      if (ec || stopping) return;
      if (latest && Clock::now() - last_render > period * 3 / 2) {
        ++n.concealed;
        render_now();
      }
      on_tick();
    });
  };
  on_tick();

  // Receiver reports and the stats line.
  asio::steady_timer report_timer(io);
  auto last_stats = Clock::now();
  Counters at_last_stats;
  std::function<void()> on_report = [&] {
    report_timer.expires_after(std::chrono::milliseconds(500));
    report_timer.async_wait([&](const boost::system::error_code& ec) {
      if (ec || stopping) return;
      if (opener) {
        const auto& seq = opener->sequence();
        protocol::ReceiverReport r;
        r.highest_sequence = static_cast<std::uint32_t>(seq.highest_extended());
        r.cumulative_lost = static_cast<std::int32_t>(std::max<std::int64_t>(0, seq.lost()));
        r.late = static_cast<std::uint32_t>(seq.late());
        r.duplicates = static_cast<std::uint32_t>(seq.duplicates());
        r.rejected = static_cast<std::uint32_t>(n.rejected);
        client->set_report(r);
      }
      const double dt = std::chrono::duration<double>(Clock::now() - last_stats).count();
      if (d.stats_interval_s > 0 && dt >= d.stats_interval_s) {
        std::fprintf(stderr, "mbasic-decoder: %.1f decoded/s, %.1f rendered/s, %.2f kbit/s wire, %llu rejected, %llu lost\n",
                     (n.decoded - at_last_stats.decoded) / dt, (n.rendered - at_last_stats.rendered) / dt,
                     (n.wire_bytes - at_last_stats.wire_bytes) * 8 / dt / 1000, static_cast<unsigned long long>(n.rejected),
                     static_cast<unsigned long long>(opener ? std::max<std::int64_t>(0, opener->sequence().lost()) : 0));
        last_stats = Clock::now();
        at_last_stats = n;
      }
      on_report();
    });
  };
  on_report();

  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (!ec) stop(0);
  });
  io.run();
  const auto& seq = opener ? opener->sequence() : protocol::SequenceTracker{};
  nlohmann::json summary = {{"kind", "summary"},
                            {"datagrams", n.datagrams},
                            {"decoded", n.decoded},
                            {"rendered", n.rendered},
                            {"concealed", n.concealed},
                            {"rejected", n.rejected},
                            {"undecodable", n.undecodable},
                            {"key_requests", n.key_requests},
                            {"lost", std::max<std::int64_t>(0, seq.lost())},
                            {"late", seq.late()},
                            {"duplicate", seq.duplicates() + n.replayed},
                            {"auth_failures", opener ? opener->auth_failures() : 0},
                            {"replays", opener ? opener->replays() : 0},
                            {"payload_bytes", n.payload_bytes},
                            {"wire_bytes", n.wire_bytes}};
  if (params_out) params_out << summary.dump() << "\n";
  std::fprintf(stderr, "mbasic-decoder: %s\n", summary.dump().c_str());
  return exit_code;
}

}  // namespace mbasic::decoder
