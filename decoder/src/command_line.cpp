#include "mbasic/decoder/command_line.hpp"

#include <charconv>
#include <cmath>
#include <functional>
#include <map>

#include "mbasic/common/command_line.hpp"
#include "mbasic/common/head_model.hpp"

namespace mbasic::decoder {

namespace {

// "key=number,key=number": each pair to take(key, value), which may refuse it; flag names the
// option in errors.
Result<void> for_each_number(const std::string& text, const char* flag,
                             const std::function<Result<void>(const std::string&, double)>& take) {
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    const std::string item = text.substr(start, end - start);
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      return make_error(ErrorCode::parse_error, std::string(flag) + ": \"" + item + "\" is not key=value");
    const std::string value = item.substr(eq + 1);
    double d = 0;
    const auto [p, ec] = std::from_chars(value.data(), value.data() + value.size(), d);
    if (ec != std::errc{} || p != value.data() + value.size() || !std::isfinite(d))
      return make_error(ErrorCode::parse_error, std::string(flag) + ": \"" + value + "\" is not a number");
    if (auto ok = take(item.substr(0, eq), d); !ok) return ok;
    start = end + 1;
  }
  return {};
}

}  // namespace

Result<HeadPose> parse_pose_text(const std::string& text) {
  std::map<std::string, double> v = {{"yaw", 0}, {"pitch", 0}, {"roll", 0}, {"x", 0}, {"y", 0}, {"z", 600}};
  auto ok = for_each_number(text, "--pose", [&](const std::string& key, double d) -> Result<void> {
    auto it = v.find(key);
    if (it == v.end())
      return make_error(ErrorCode::parse_error, "--pose: unknown key \"" + key + "\" (yaw, pitch, roll, x, y, z)");
    it->second = d;
    return {};
  });
  if (!ok) return ok.error();
  if (std::abs(v["yaw"]) > 90 || std::abs(v["pitch"]) > 90 || std::abs(v["roll"]) > 180)
    return make_error(ErrorCode::parse_error, "--pose: yaw and pitch within 90 degrees, roll within 180");
  if (!(v["z"] >= 100 && v["z"] <= 10000)) return make_error(ErrorCode::parse_error, "--pose: z must be 100..10000 mm");
  return HeadPose::from_euler_deg(v["yaw"], v["pitch"], v["roll"], Vec3(v["x"], v["y"], v["z"]));
}

Result<SynthesisParams> apply_param_text(const std::string& text, SynthesisParams base) {
  auto ok = for_each_number(text, "--set", [&](const std::string& key, double d) -> Result<void> {
    const auto param = param_from_name(key);
    if (!param)
      return make_error(ErrorCode::parse_error, "--set: unknown parameter \"" + key + "\" (the 19 muscles and jaw)");
    if (!(d >= 0 && d <= 1)) return make_error(ErrorCode::parse_error, "--set: " + key + " must be in [0, 1]");
    base[*param] = d;
    return {};
  });
  if (!ok) return ok.error();
  return base;
}

Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args) {
  CommandLineOutcome out;
  auto& o = out.options;
  CLI::App app{"mbasic-decoder: feature points in, a synthesized face out", "mbasic-decoder"};
  add_common_options(app, "mbasic-decoder", o.log_level);
  app.add_option("--listen", o.listen, "UDP address:port to receive the stream on (port 0: any free port)");
  auto& d = o.daemon;
  app.add_option("--connect", d.connect, "the encoder's control channel HOST:PORT (starts the display pipeline)");
  app.add_flag(
      "--in-band", d.in_band,
      "no control channel: start from the stream's own description (an encoder's --describe-every; a viewer behind a relay; with --replay, a capture of such a stream)");
  auto* janus = app.add_option(
      "--janus", d.janus,
      "watch the stream through Janus: its HTTP API, http://HOST:PORT/janus (WebRTC; implies --in-band)");
  app.add_option("--mountpoint", d.mountpoint, "with --janus: the streaming mountpoint's id")
      ->check(CLI::Range(std::uint64_t{1}, std::uint64_t{1} << 53))
      ->needs(janus);
  app.add_option("--janus-secrets", d.janus_secrets,
                 "with --janus: relay/janus.sh's secrets.env (the API secret and the mountpoint's pin)")
      ->needs(janus);
  app.add_option("--advertise-media-port", d.advertise_media_port,
                 "tell the encoder to send to this port (a relay in between)")
      ->check(CLI::Range(1, 65535));
  app.add_option("--key", d.key_file, "pre-shared key file (without one, only loopback encoders)");
  app.add_flag("--insecure", d.insecure, "allow an unauthenticated session with a non-loopback encoder");
  app.add_option(
      "--multicast-interface", d.multicast_interface,
      "interface name or IPv4 address to join the encoder's multicast group on (default: the kernel's choice)");
  app.add_option("--render", d.render, "none | offscreen | window (needs a display; q or Esc closes it)")
      ->check(CLI::IsMember({"none", "offscreen", "window"}));
  app.add_option("--view", d.view,
                 "framed (the head fills two thirds of the frame, its drift smoothed) | camera (the encoder's view; "
                 "with --render-expression: --pose as given)")
      ->check(CLI::IsMember({"framed", "camera"}));
  app.add_option(
         "--render-mode", d.mode,
         "wireframe | flat | gouraud (lit at the vertices) | phong (lit per pixel, with highlights) | textured (with the "
         "encoder's neutral frame)")
      ->check(CLI::IsMember({"wireframe", "flat", "gouraud", "phong", "textured"}));
  auto* msaa_opt =
      app.add_option("--msaa", d.msaa,
                     "samples a pixel for antialiased edges: 0 (none), 2, 4, 8 (with --render-expression: default 4)")
          ->check(CLI::IsMember({0, 2, 4, 8}));
  app.add_option("--fps", d.fps, "render ticks per second")->check(CLI::Range(1.0, 240.0));
  app.add_option("--playout-delay", d.playout_delay_ms,
                 "jitter buffer: ms a packet after a gap waits for the missing one (in-order packets never wait)")
      ->check(CLI::Range(0.0, 2000.0));
  app.add_option("--record-video", d.video, "write the rendered frames to this video file (.avi: MJPEG)");
  app.add_option("--frames-dir", d.frames_dir, "write rendered frames as PNG into this folder");
  app.add_option("--save-every", d.save_every, "with --frames-dir: every N-th rendered frame")
      ->check(CLI::Range(1, 100000));
  app.add_option("--stop-after", d.frames, "stop after N decoded frames")->check(CLI::Range(0L, 100000000L));
  app.add_option("--params-out", d.params_out,
                 "JSON lines: every decoded frame's pose and parameters, every rendered tick");
  app.add_flag("--reconnect", d.reconnect,
               "when the encoder goes away (or is not up yet), try again and follow its next session");
  app.add_option("--record", d.record, "write every received datagram to FILE.pcapng (replay it with --replay)");
  app.add_option("--replay", d.replay,
                 "decode a pcap or pcapng capture instead of the network (with --key for a sealed stream)");
  app.add_flag("--replay-fast", d.replay_fast, "with --replay: as fast as possible, not at the capture's pace");
  app.add_option("--replay-port", d.replay_port, "with --replay: only datagrams to this UDP port")
      ->check(CLI::Range(1, 65535));
  app.add_option("--stats-interval", d.stats_interval_s, "seconds between stats lines (0: none)")
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option(
      "--head-model", o.head_mesh,
      "the head: makehuman (default) or cgal, or a mesh file (any format assimp reads) with --head-annotation");
  app.add_option("--head-annotation", o.head_annotation, "annotation of --head-model (JSON, docs/head-model.md)");
  StillOptions still;
  auto* expr = app.add_option(
      "--render-expression", still.expression,
      "render one still of an expression (neutral, smile, laugh, fear, sad, anger, disgust, surprise) and exit; "
      "all: each of them into the folder --out, with a contact sheet");
  app.add_option("--pose", still.pose_text, "yaw=DEG,pitch=DEG,roll=DEG,x=MM,y=MM,z=MM (default z=600)")->needs(expr);
  app.add_option("--mode", still.mode, "wireframe | flat | gouraud | phong")->needs(expr);
  app.add_option("--set", still.set_text,
                 "PARAM=VALUE,...: parameters (0..1) over the expression's, e.g. lid_r=1,lid_l=1 for a blink")
      ->needs(expr);
  app.add_flag("--muscles", still.muscles, "draw the muscles")->needs(expr);
  app.add_flag("--points", still.points, "draw the feature points")->needs(expr);
  app.add_option("--width", still.width, "image width")->check(CLI::Range(16, 4096))->needs(expr);
  app.add_option("--height", still.height, "image height")->check(CLI::Range(16, 4096))->needs(expr);
  app.add_option("--focal", still.focal_px, "focal length in pixels")->check(CLI::Range(10.0, 100000.0))->needs(expr);
  auto* out_opt = app.add_option("--out", still.out, "PNG (or any image file OpenCV writes)")->needs(expr);
  app.add_flag(
         "--window", still.window,
         "show an interactive window: 1/2/3/4/5 wireframe/flat/Gouraud/textured/phong, m muscles, p points, e next expression, "
         "arrows turn, r reset, q or Esc quit")
      ->needs(expr);
  app.add_option("--video", still.video,
                 "write an animation (neutral to the expression and back, the head turning) as a video file "
                 "(.avi: MJPG, .mp4: mp4v) of --frames frames (default 60) at 30 fps")
      ->needs(expr);
  app.add_option("--texture", still.texture, "the speaker's neutral frame (an image of --width x --height)")
      ->needs(expr);
  app.add_option("--texture-points", still.texture_points,
                 "its feature points, one JSON object (../shared/FEATURE-POINTS.md)")
      ->needs(expr);
  app.add_option("--frames", still.frames, "with --window: close after N frames")
      ->check(CLI::Range(0, 1000000))
      ->needs(expr);
  auto parsed = mbasic::parse_command_line(app, "mbasic-decoder", args);
  if (!parsed) return parsed.error();
  out.exit_now = parsed->exit_now;
  out.text = parsed->text;
  still.out_given = out_opt->count() > 0;
  if (msaa_opt->count() > 0) still.msaa = d.msaa;
  if (!d.janus.empty()) d.in_band = true;
  if (d.in_band && !d.connect.empty())
    return make_error(
        ErrorCode::parse_error,
        "mbasic-decoder: --in-band takes the session from the stream, --connect from the encoder: one of them");
  if (d.in_band &&
      (d.advertise_media_port || (d.reconnect && d.janus.empty()) || (!d.replay.empty() && !d.janus.empty())))
    return make_error(
        ErrorCode::parse_error,
        "mbasic-decoder: --in-band has no control channel (no --advertise-media-port, --reconnect: it follows a new session "
        "by itself; with --janus, --reconnect watches again when Janus goes); --janus reads the network (not --replay)");
  if (still.texture.empty() != still.texture_points.empty())
    return make_error(ErrorCode::parse_error, "mbasic-decoder: --texture and --texture-points go together");
  if (still.expression == "all" && (!still.out_given || still.window || !still.video.empty()))
    return make_error(
        ErrorCode::parse_error,
        "mbasic-decoder: --render-expression all writes stills: it needs --out DIR (no --window, no --video)");
  if (!still.video.empty() && still.window)
    return make_error(ErrorCode::parse_error, "mbasic-decoder: --video and --window are two different outputs");
  if (still.mode == "textured" && still.texture.empty())
    return make_error(ErrorCode::parse_error, "mbasic-decoder: --mode textured needs --texture and --texture-points");
  if (!still.set_text.empty() && !apply_param_text(still.set_text, {}).ok())
    return apply_param_text(still.set_text, {}).error();
  if (!still.expression.empty()) o.still = still;
  if (auto ok = check_head_option(o.head_mesh, o.head_annotation); !ok)
    return make_error(ok.error().code, "mbasic-decoder: " + ok.error().message);
  return out;
}

}  // namespace mbasic::decoder
