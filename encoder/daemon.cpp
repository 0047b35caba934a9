// mbasic-encoder's capture pipeline: source -> analyzer -> codec -> seal -> UDP to every
// connected decoder, with the TCP control server they connect to. Thin glue over encoder/,
// protocol/ and protocol/transport/; one thread, one io_context polled between frames (the
// analyzer's periodic re-detection runs on a worker of its own, as idle work).
#include "daemon.hpp"

#include <algorithm>
#include <optional>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <thread>

#include <boost/asio/signal_set.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "mbasic/encoder/one_euro.hpp"
#include "mbasic/encoder/analyzer.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "mbasic/common/log.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/address.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"
#include "mbasic/transport/capture.hpp"

namespace mbasic::encoder {
namespace {

using Clock = std::chrono::steady_clock;
namespace asio = boost::asio;

std::int64_t now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now().time_since_epoch()).count();
}

int fail(const Error& e, int code) {
  std::fprintf(stderr, "mbasic-encoder: %s\n", e.message.c_str());
  return code;
}

// The speaker's neutral face: per point, the median over the calibration frames where it was
// found in most of them.
FeaturePointSet median_points(const std::vector<FeaturePointSet>& sets) {
  FeaturePointSet out;
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
    std::vector<double> xs, ys;
    for (const auto& s : sets)
      if (s.valid(static_cast<FeaturePointId>(k))) xs.push_back(s.position[k].x), ys.push_back(s.position[k].y);
    if (xs.size() * 2 <= sets.size() || xs.empty()) continue;
    std::nth_element(xs.begin(), xs.begin() + static_cast<std::ptrdiff_t>(xs.size() / 2), xs.end());
    std::nth_element(ys.begin(), ys.begin() + static_cast<std::ptrdiff_t>(ys.size() / 2), ys.end());
    out.set(static_cast<FeaturePointId>(k), Vec2(xs[xs.size() / 2], ys[ys.size() / 2]));
  }
  return out;
}

// How far the points move over sets[first, first + n): the largest range of any coordinate
// of any point valid in all of them.
double points_spread(const std::vector<FeaturePointSet>& sets, std::size_t first, std::size_t n) {
  double spread = 0;
  for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
    double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
    bool all = true;
    for (std::size_t i = first; i < first + n; ++i) {
      if (!sets[i].valid(static_cast<FeaturePointId>(k))) { all = false; break; }
      const Vec2 p = sets[i].position[k];
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
    }
    if (all) spread = std::max({spread, x1 - x0, y1 - y0});
  }
  return spread;
}

}  // namespace

int run_capture_pipeline(const EncoderOptions& o) {
  const Logger logger("mbasic-encoder", parse_log_level(o.log_level).ok() ? *parse_log_level(o.log_level) : LogLevel::info);
  auto listen = transport::parse_endpoint(o.control, true);
  if (!listen) return fail(listen.error(), 2);
  std::optional<protocol::Key> psk;
  if (!o.key_file.empty()) {
    auto k = protocol::load_key_file(o.key_file);
    if (!k) return fail(k.error(), 10);
    psk = *k;
  }
  // Listening on a non-loopback address without a key exposes the stream: refused unless
  // --insecure (docs/protocol.md).
  if (auto ok = transport::check_security_policy(*listen, psk.has_value(), o.insecure); !ok) return fail(ok.error(), 10);
  std::optional<transport::Endpoint> group;
  transport::MulticastInterface group_interface;
  if (!o.multicast.empty()) {
    auto g = transport::parse_multicast_group(o.multicast);
    if (!g) return fail(g.error(), 2);
    // A group reaches everyone on the LAN who joins it: the same rule as a LAN address.
    if (auto ok = transport::check_security_policy(*g, psk.has_value(), o.insecure); !ok) return fail(ok.error(), 10);
    auto i = transport::find_multicast_interface(o.multicast_interface);
    if (!i) return fail(i.error(), 9);
    group = *g;
    group_interface = *i;
  } else if (!o.multicast_interface.empty()) {
    return fail(make_error(ErrorCode::invalid_argument, "--multicast-interface needs --multicast"), 2);
  }
  protocol::CodecSettings codec;
  codec.quant_step_px = o.quant_step;
  codec.key_interval_s = o.key_interval_s;
  auto encoder = protocol::FrameEncoder::create(codec);
  if (!encoder) return fail(encoder.error(), 2);

  auto source = open_source(o.source, source_options(o));
  if (!source) return fail(source.error(), source.error().code == ErrorCode::unavailable ? 8 : 7);
  // --extractor truth: the synthetic camera's own points stand in for the analyzer.
  const bool use_truth = o.extractor == "truth";
  // The daemon re-detects beside the tracking: a frame's latency is the tracking search's.
  // None at all for the truth.
  std::unique_ptr<FeatureExtractor> extractor;
  if (!use_truth) {
    auto made = make_extractor(o.extractor, !o.no_tracking, true);
    if (!made) return fail(made.error(), 7);
    extractor = std::move(*made);
  }
  bool from_fallback = false;  // pfpe+dlib: dlib answered the last analysis
  auto analyze = [&](const CapturedFrame& f) -> Result<FeaturePointSet> {
    from_fallback = false;
    if (use_truth) {
      if (!f.truth) return make_error(ErrorCode::invalid_argument, "--extractor truth: the source has no truth");
      return f.truth->points;
    }
    auto a = extractor->analyze(f.bgr);
    if (!a) return a.error();
    from_fallback = a->from_fallback;
    return a->points;
  };
  std::ofstream truth_out;
  if (!o.truth_out.empty()) {
    truth_out.open(o.truth_out);
    if (!truth_out) return fail(make_error(ErrorCode::io_error, "cannot write " + o.truth_out), 6);
  }
  const double fps = (*source)->fps() > 0 ? (*source)->fps() : o.fps;
  const bool pace = !o.no_pace && (o.source.rfind("synthetic", 0) == 0 || o.source.rfind("file:", 0) == 0 ||
                                   o.source.rfind("images:", 0) == 0);

  // Calibration: the median points of the first steady frames are the speaker's neutral
  // face (a run of --calibration-frames frames in which no point moves more than 2 px; if
  // none comes within four times as many frames, the steadiest run).
  std::vector<CapturedFrame> held;
  std::vector<FeaturePointSet> face_sets;
  std::vector<std::size_t> face_at;  // index into held of each face frame
  std::optional<std::size_t> steady_start;
  const auto n_cal = static_cast<std::size_t>(o.calibration_frames);
  for (int i = 0; i < o.calibration_frames * 4 && !steady_start; ++i) {
    auto f = (*source)->next();
    if (!f) {
      if (f.error().code == ErrorCode::end_of_stream) break;
      continue;
    }
    if (auto a = analyze(*f)) {
      face_sets.push_back(*a);
      face_at.push_back(held.size());
      if (face_sets.size() >= n_cal && points_spread(face_sets, face_sets.size() - n_cal, n_cal) <= 2.0)
        steady_start = face_sets.size() - n_cal;
    }
    held.push_back(std::move(*f));
  }
  if (!steady_start && face_sets.size() >= n_cal) {
    double best = 1e30;
    for (std::size_t w = 0; w + n_cal <= face_sets.size(); ++w)
      if (const double spread = points_spread(face_sets, w, n_cal); spread < best) best = spread, steady_start = w;
  }
  std::vector<FeaturePointSet> neutral_sets;
  cv::Mat neutral_frame;  // the calibration's first frame: the decoders' texture
  if (steady_start) {
    neutral_sets.assign(face_sets.begin() + static_cast<std::ptrdiff_t>(*steady_start),
                        face_sets.begin() + static_cast<std::ptrdiff_t>(*steady_start + n_cal));
    neutral_frame = held[face_at[*steady_start]].bgr.clone();
  } else if (!face_sets.empty()) {
    neutral_sets = face_sets;
    neutral_frame = held[face_at.front()].bgr.clone();
  }
  if (held.empty()) return fail(make_error(ErrorCode::unavailable, "the source gave no frames"), 8);
  if (extractor) extractor->reset();
  // A file or the synthetic camera streams its calibration frames too (they are the start of
  // its content); a camera's are stale by the time decoders are there: it streams live.
  logger.log(LogLevel::info, "calibrated on %zu frames%s", held.size(),
             (*source)->live() ? "; a camera: streaming from its next frame" : "; they are streamed first");
  protocol::Calibration calibration;
  const cv::Size size = held.front().bgr.size();
  const PinholeCamera cam = (*source)->camera().value_or(PinholeCamera::create(size.width, size.width, size.height).value());
  calibration.fx = cam.fx();
  calibration.fy = cam.fy();
  calibration.cx = cam.cx();
  calibration.cy = cam.cy();
  calibration.width = static_cast<std::uint16_t>(size.width);
  calibration.height = static_cast<std::uint16_t>(size.height);
  calibration.neutral = median_points(neutral_sets);
  if (o.send_neutral_frame && !neutral_frame.empty()) {
    std::vector<std::uint8_t> jpeg;
    if (cv::imencode(".jpg", neutral_frame, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90}) && jpeg.size() < 400 * 1024) calibration.jpeg = jpeg;
  }

  asio::io_context io;
  transport::ControlServer::Config cfg;
  cfg.listen = *listen;
  cfg.psk = psk;
  cfg.nonce = protocol::random_session_nonce();
  const std::uint32_t ssrc = protocol::random_u32();
  cfg.params.ssrc = ssrc;
  cfg.params.quant_step_64 = static_cast<std::uint16_t>(std::lround(o.quant_step * 64));
  cfg.params.key_interval_ms = static_cast<std::uint32_t>(std::lround(o.key_interval_s * 1000));
  cfg.params.secure = psk.has_value();
  cfg.calibration = calibration;
  if (group) {
    cfg.params.multicast_group = group->address.to_string();
    cfg.params.media_port = group->port;
  }
  auto sender = transport::MediaSender::open(io, group.value_or(*listen), o.multicast_ttl, group_interface);
  if (!sender) return fail(sender.error(), 9);
  if (group) sender->add_destination(*group);
  // Decoders through the handshake, and those of them whose first report said they can
  // receive the stream (--wait-decoders counts these).
  std::vector<transport::Endpoint> established, ready;
  const auto forget_peer = [](std::vector<transport::Endpoint>& peers, const transport::Endpoint& peer) {
    peers.erase(std::remove(peers.begin(), peers.end(), peer), peers.end());
  };
  std::uint64_t key_requests = 0, reports = 0;
  bool sending_fails = false;  // the last send failed
  protocol::ReceiverReport last_report{};
  transport::ControlServer::Callbacks cb;
  cb.on_established = [&](const transport::Endpoint& peer, std::optional<transport::Endpoint> media_to) {
    established.push_back(peer);
    // Multicast: the decoder joins the group (SessionParams name it); no unicast copy, and
    // its key frame once it says it has joined (on_ready).
    if (media_to && !group) sender->add_destination(*media_to);
    if (!group) encoder->request_key_frame();  // the newcomer starts exact at once
    logger.log(LogLevel::info, "decoder %s connected, media to %s", peer.to_string().c_str(),
               group ? group->to_string().c_str() : (media_to ? media_to->to_string().c_str() : "(none)"));
  };
  cb.on_closed = [&](const transport::Endpoint& peer, std::optional<transport::Endpoint> media_to, const Error& why) {
    if (media_to && !group) sender->remove_destination(*media_to);
    forget_peer(established, peer);
    forget_peer(ready, peer);
    logger.log(LogLevel::info, "decoder %s left: %s", peer.to_string().c_str(), why.message.c_str());
  };
  cb.on_key_frame_request = [&](const transport::Endpoint&) {
    ++key_requests;
    encoder->request_key_frame();
  };
  cb.on_ready = [&](const transport::Endpoint& peer) {
    ready.push_back(peer);
    if (group) encoder->request_key_frame();
    logger.log(LogLevel::info, "decoder %s ready", peer.to_string().c_str());
  };
  cb.on_report = [&](const transport::Endpoint&, const protocol::ReceiverReport& r) {
    ++reports;
    last_report = r;
  };
  auto server = transport::ControlServer::start(io, cfg, cb);
  if (!server) return fail(server.error(), 9);
  logger.log(LogLevel::info, "%s, control on %s, ssrc %08x, %s, media %s", (*source)->description().c_str(),
               (*server)->local_endpoint().to_string().c_str(), ssrc, psk ? "authenticated" : "unauthenticated",
               group ? ("to multicast group " + group->to_string()).c_str() : "unicast to each decoder");
  protocol::PacketSealer sealer(cfg.params.secure ? std::optional<protocol::Key>(protocol::derive_media_key(*psk, cfg.nonce, ssrc))
                                                  : std::nullopt,
                                ssrc, o.first_sequence.value_or(protocol::random_u32() & 0xFFFFu));
  // Decoders learn where the stream is from the control channel (StreamPosition): after an
  // outage longer than a sequence cycle, or joining a stream past its first.
  (*server)->set_stream_position(sealer.next_extended_sequence());

  std::unique_ptr<transport::PcapngWriter> recorder;
  if (!o.record.empty()) {
    transport::SessionDescription sd;
    sd.ssrc = ssrc;
    sd.payload_type = cfg.params.payload_type;
    sd.secure = cfg.params.secure;
    sd.encoder_nonce = cfg.nonce;
    sd.camera = calibration;
    auto w = transport::PcapngWriter::create(o.record, transport::describe_session(sd));
    if (!w) return fail(w.error(), 6);
    recorder = std::move(*w);
  }

  bool stopping = false;
  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (!ec) stopping = true;
  });
  // Not the handshake's end: a decoder joins a multicast group only when the session
  // parameters arrive, and the first (key) frame could miss it.
  while (!stopping && static_cast<int>(ready.size()) < o.wait_decoders) io.run_for(std::chrono::milliseconds(20));

  const long limit = o.frames_given ? o.frames : -1;
  std::uint64_t captured = 0, analyzed = 0, sent = 0, payload_bytes = 0, wire_bytes = 0, unreadable = 0, not_searched = 0,
                by_fallback = 0;
  FaceSearchPacer pacer(o.no_face_skip);
  const auto start = Clock::now();
  auto last_stats = start;
  std::uint64_t bytes_at_stats = 0, frames_at_stats = 0;
  int exit_code = 0;
  std::size_t held_at = (*source)->live() ? held.size() : 0;
  PointSetFilter smoother;
  for (long i = 0; !stopping && (limit < 0 || i < limit); ++i) {
    Result<CapturedFrame> f = held_at < held.size() ? Result<CapturedFrame>(std::move(held[held_at++])) : (*source)->next();
    const std::int64_t capture_us = now_us();
    if (!f) {
      if (f.error().code == ErrorCode::end_of_stream) break;
      ++unreadable;
      logger.log(LogLevel::warn, "%s", f.error().message.c_str());
      io.poll();
      continue;
    }
    ++captured;
    // The RTP timestamp is the capture time on the 90 kHz clock (monotonic, so a harness on
    // the same machine can measure latency).
    const auto ts90k = static_cast<std::uint32_t>((capture_us * 9 / 100) & 0xffffffffu);
    Result<FeaturePointSet> a = make_error(ErrorCode::no_face, "no face: not searched (--no-face-skip)");
    if (pacer.search_this_frame()) {
      a = analyze(*f);
      pacer.searched(a.ok());
    } else {
      ++not_searched;
    }
    // --smooth: the One Euro filter on the points, by the frame's own capture time; a frame
    // without a face restarts it.
    if (o.smooth) {
      if (a) *a = smoother.filter(*a, f->timestamp_us * 1e-6);
      else smoother.reset();
    }
    nlohmann::json line = {{"ts90k", ts90k}, {"capture_us", capture_us}, {"index", f->index}};
    if (a) {
      ++analyzed;
      if (from_fallback) {
        ++by_fallback;
        line["from_fallback"] = true;
      }
      const protocol::Frame frame{*a, ts90k};
      auto e = encoder->encode(frame);
      if (!e) {
        logger.log(LogLevel::error, "%s", e.error().message.c_str());
      } else if (sender->destination_count() > 0) {
        auto datagram = sealer.seal(e->bytes, ts90k, e->type == protocol::FrameType::key);
        (*server)->set_stream_position(sealer.next_extended_sequence());
        // The encoder's share of the latency ends as the datagram goes to the kernel: stamped
        // before the call, since the decoder's process may run (and finish the frame) before
        // this one is scheduled again after it.
        const std::int64_t sending_us = now_us();
        auto sent_ok = datagram ? sender->send(*datagram) : Result<void>(datagram.error());
        // The first failure of a run of them is worth a line (an unreachable group, a
        // decoder gone); the summary counts them all.
        if (!sent_ok && !sending_fails) logger.log(LogLevel::warn, "%s", sent_ok.error().message.c_str());
        sending_fails = !sent_ok;
        if (sent_ok) {
          if (recorder) {
            const auto wall = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch());
            for (const auto& to : sender->destinations()) (void)recorder->write_udp(wall.count(), sender->local_endpoint(), to, *datagram);
          }
          ++sent;
          line["sent_us"] = sending_us;
          payload_bytes += e->bytes.size();
          wire_bytes += datagram->size();
          line["sent"] = true;
          line["key"] = e->type == protocol::FrameType::key;
          line["state_hash"] = encoder->state_hash();
        }
      }
      line["points"] = to_json(*a, "")["points"];
    } else {
      line["error"] = a.error().message;
    }
    if (truth_out) {
      if (f->truth) {
        double yaw, pitch, roll;
        f->truth->pose.to_euler_deg(yaw, pitch, roll);
        const auto& t = f->truth->pose.head_to_camera.translation;
        line["truth"]["pose"] = {{"yaw", yaw}, {"pitch", pitch}, {"roll", roll}, {"x", t.x}, {"y", t.y}, {"z", t.z}};
        for (const auto& row : param_table()) line["truth"]["params"][std::string(row.name)] = f->truth->params[row.id];
        line["truth"]["points"] = to_json(f->truth->points, "")["points"];
      }
      truth_out << line.dump() << "\n";
    }
    io.poll();
    const double dt = std::chrono::duration<double>(Clock::now() - last_stats).count();
    if (o.stats_interval_s > 0 && dt >= o.stats_interval_s) {
      logger.log(LogLevel::info, "%.1f fps, %.2f kbit/s payload, %d decoders, loss reported %d",
                   (captured - frames_at_stats) / dt, (payload_bytes - bytes_at_stats) * 8 / dt / 1000, static_cast<int>(established.size()),
                   last_report.cumulative_lost);
      last_stats = Clock::now();
      bytes_at_stats = payload_bytes;
      frames_at_stats = captured;
    }
    if (pace) {
      std::this_thread::sleep_until(start + std::chrono::microseconds(static_cast<std::int64_t>((i + 1) * 1e6 / fps)));
    }
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  // Tell the decoders the session is over, and give the goodbyes a moment to leave.
  (*server)->stop();
  io.run_for(std::chrono::milliseconds(100));
  const nlohmann::json summary = {{"kind", "summary"},
                                  {"captured", captured},
                                  {"analyzed", analyzed},
                                  {"not_searched", not_searched},
                                  {"by_fallback", by_fallback},
                                  {"sent", sent},
                                  {"send_errors", sender->send_errors()},
                                  {"unreadable", unreadable},
                                  {"payload_bytes", payload_bytes},
                                  {"wire_bytes", wire_bytes},
                                  {"seconds", seconds},
                                  {"key_requests", key_requests},
                                  {"reports", reports},
                                  {"fps", fps}};
  if (truth_out) truth_out << summary.dump() << "\n";
  logger.log(LogLevel::info, "%s", summary.dump().c_str());
  return exit_code;
}

}  // namespace mbasic::encoder
