#include "mbasic/encoder/command_line.hpp"

#include <cmath>

#include "mbasic/encoder/analyzer.hpp"

#include "mbasic/common/command_line.hpp"

namespace mbasic::encoder {

SourceOptions source_options(const EncoderOptions& o) {
  SourceOptions so;
  so.width = o.width;
  so.height = o.height;
  so.fps = o.fps;
  so.pixel_format = o.pixel_format;
  so.seed = o.seed;
  so.cluttered = o.cluttered;
  so.synthetic_head = o.synthetic_head;
  so.noise = o.noise;
  return so;
}

Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args) {
  CommandLineOutcome out;
  CLI::App app{"mbasic-encoder: camera frames in, 22 facial feature points out", "mbasic-encoder"};
  add_common_options(app, "mbasic-encoder", out.options.log_level);
  app.add_option(
      "--source", out.options.source,
      "frame source: synthetic[:talk|expressions|head-turn|blink|asymmetry|mixed|SCRIPT.json], images:DIR|'GLOB', file:VIDEO, "
      "gst:PIPELINE, v4l2:/dev/videoN");
  app.add_option("--width", out.options.width, "capture width (v4l2, synthetic)")->check(CLI::Range(64, 8192));
  app.add_option("--height", out.options.height, "capture height (v4l2, synthetic)")->check(CLI::Range(48, 8192));
  app.add_option("--fps", out.options.fps, "capture frame rate (v4l2, synthetic)")->check(CLI::Range(1.0, 240.0));
  app.add_option("--pixel-format", out.options.pixel_format, "v4l2 pixel format")
      ->check(CLI::IsMember({"YUYV", "MJPG"}, CLI::ignore_case));
  app.add_option("--list-formats", out.options.list_formats, "print the formats of a V4L2 DEVICE and exit");
  app.add_option(
         "--extractor", out.options.extractor,
         "feature point extractor: auto (default: mesh on cameras, video files and GStreamer, pfpe on the "
         "synthetic camera), mesh (BlazeFace and MediaPipe's face mesh, the lids from its iris model), mesh-plain "
         "(the mesh's own lids: no eye model, about 3 ms a frame less), pfpe (the paper's, with an eye detector "
         "where its dark objects give no eyes), pfpe-paper (the paper's steps alone), dlib, pfpe+dlib; truth "
         "(capture pipeline, synthetic source only) sends the camera's true points, to measure everything after "
         "the analyzer")
      ->check(CLI::IsMember({"auto", "mesh", "mesh-plain", "pfpe", "pfpe-paper", "dlib", "pfpe+dlib", "truth"}));
  auto* camera =
      app.add_option("--camera", out.options.camera_file,
                     "the camera's calibration (OpenCV's camera_matrix and distortion_coefficients, YAML/XML/JSON); "
                     "the points are undistorted before they are sent");
  auto* hfov =
      app.add_option("--hfov", out.options.hfov_deg, "the camera's horizontal field of view in degrees (no distortion)")
          ->check(CLI::Range(20.0, 170.0));
  camera->excludes(hfov);
  app.add_flag("--no-tracking", out.options.no_tracking,
               "a full detection on every frame (no search around the last one)");
  app.add_option("--no-face-skip", out.options.no_face_skip,
                 "capture pipeline: after frames without a face, up to N frames pass unsearched before the next search "
                 "(a search that finds nothing costs a full detection; 0: search every frame)")
      ->check(CLI::Range(0, 300));
  app.add_flag("--analyze", out.options.analyze, "analyze the source's frames and exit (no network)");
  app.add_flag("--json", out.options.json, "with --analyze: one JSON line per frame on stdout");
  app.add_option("--draw", out.options.draw_dir, "with --analyze: write each frame with its points drawn to DIR");
  app.add_flag("--smooth", out.options.smooth,
               "One Euro filter on the points (video and camera sources; --analyze or the capture pipeline)");
  auto& o = out.options;
  app.add_option("--control", o.control, "TCP address:port decoders connect to (port 0: any)");
  app.add_option("--key", o.key_file, "pre-shared key file (without one, only loopback decoders)");
  app.add_flag("--insecure", o.insecure, "allow unauthenticated sessions with non-loopback decoders");
  app.add_option("--multicast", o.multicast,
                 "send the stream to this multicast GROUP:PORT (decoders join it) instead of unicast");
  app.add_option("--multicast-ttl", o.multicast_ttl, "multicast hops (1: this LAN only)")->check(CLI::Range(1, 255));
  app.add_option("--multicast-interface", o.multicast_interface,
                 "interface name or IPv4 address multicast leaves from");
  app.add_option("--send-to", o.send_to,
                 "also send the stream to HOST:PORT whoever is connected (a Janus mountpoint's data port; repeatable)");
  app.add_option(
         "--describe-every", o.describe_every_s,
         "seconds between the stream's descriptions in band, each before a key frame, for viewers with no control channel "
         "(0: never; default: every key frame with --send-to, else never)")
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option(
         "--carousel-kbps", o.carousel_kbps,
         "send the neutral frame (the texture) in band too, round and round at this many kbit/s, for viewers with no control "
         "channel (0: not in band)")
      ->check(CLI::Range(0.0, 1000.0));
  app.add_option("--quant", o.quant_step, "quantization step, pixels (a multiple of 1/64)")
      ->check(CLI::Range(1.0 / 64, 255.0 / 64));
  app.add_option(
         "--rd-lambda", o.rd_lambda,
         "the residuals' rate-distortion choice: what a bit is worth in squared quantization steps (0: round every point to the nearest step)")
      ->check(CLI::Range(0.0, 100.0));
  app.add_option(
         "--frames-per-packet", o.frames_per_packet,
         "frames joined in one datagram: fewer headers and tags on the wire, N - 1 frame times more latency (1..8)")
      ->check(CLI::Range(1, static_cast<int>(protocol::kMaxFramesPerPayload)));
  app.add_option("--codec-version", o.codec_version, "the payload bitstream: 2 (default) or 1 (for decoders before it)")
      ->check(CLI::IsMember({1u, 2u}));
  app.add_option("--key-interval", o.key_interval_s, "seconds between key frames")->check(CLI::Range(0.05, 60.0));
  app.add_option("--rate-kbps", o.rate_kbps,
                 "hold this payload rate by moving the quantization step (from --quant) at key frames (0: off)")
      ->check(CLI::Range(0.0, 1000.0));
  app.add_option("--tag-bits", o.tag_bits,
                 "the datagrams' authentication tag: 128 (Poly1305's whole) or 80 (SRTP's default length)")
      ->check(CLI::IsMember({128, 80}));
  std::string profile = "0";
  app.add_option("--profile", profile,
                 "point profile: 0 (paper, the 22 points and the chin) or 1 (lip_contour: and the lips' 16)")
      ->check(CLI::IsMember({"0", "1", "paper", "lip_contour"}));
  // Off by default: with them on, dlib's false blinks on franck's held-out half grew 2 of 34
  // -> 8 of 37 (docs/benchmarks/fidelity.md, "The eyes' gaze").
  std::string eyes = "off";
  app.add_option("--eyes", eyes,
                 "send the irises (where the eyes look; the decoder turns its eyes): off (default), on, or auto "
                 "(on with an extractor that finds them, mesh or truth)")
      ->check(CLI::IsMember({"auto", "on", "off"}));
  app.add_option("--wait-decoders", o.wait_decoders, "capture only once N decoders are connected and ready to receive")
      ->check(CLI::Range(0, 64));
  app.add_flag("--no-pace", o.no_pace, "do not pace file and synthetic sources to their frame rate");
  app.add_option("--calibration-frames", o.calibration_frames, "frames whose median points are the neutral face")
      ->check(CLI::Range(1, 300));
  app.add_option("--truth-out", o.truth_out, "JSON lines: each frame's capture time, analysis and (synthetic) truth");
  app.add_flag("!--no-neutral-frame", o.send_neutral_frame,
               "do not send decoders the first frame (JPEG) for texture mapping");
  app.add_option("--record", o.record, "write every sent datagram to FILE.pcapng (mbasic-decoder --replay reads it)");
  app.add_option(
         "--first-sequence", o.first_sequence,
         "the stream's first extended sequence number (to test the 16-bit rollover; default: random, first cycle)")
      ->check(CLI::Range(std::uint64_t{0}, std::uint64_t{1} << 40));
  app.add_option("--stats-interval", o.stats_interval_s, "seconds between stats lines (0: none)")
      ->check(CLI::Range(0.0, 3600.0));
  app.add_option("--dump", out.options.dump_dir, "write --frames frames with their ground truth to DIR and exit");
  auto* frames = app.add_option("--frames", out.options.frames, "frames to --dump, or at most to --analyze")
                     ->check(CLI::Range(1, 10000000));
  app.add_option("--seed", out.options.seed, "seed of the synthetic camera");
  app.add_flag("--cluttered", out.options.cluttered, "synthetic camera: a cluttered background");
  app.add_option("--synthetic-head", out.options.synthetic_head,
                 "synthetic camera: the head it films (makehuman, the default, or cgal)")
      ->check(CLI::IsMember({"cgal", "makehuman"}));
  app.add_option("--noise", out.options.noise, "synthetic camera: sensor noise sigma (8-bit levels)")
      ->check(CLI::Range(0.0, 64.0));
  auto parsed = mbasic::parse_command_line(app, "mbasic-encoder", args);
  if (!parsed) return parsed.error();
  out.options.frames_given = frames->count() > 0;
  auto point_profile = point_profile_from_name(profile);
  if (!point_profile)
    return make_error(ErrorCode::parse_error, "mbasic-encoder: --profile: " + point_profile.error().message);
  out.options.profile = *point_profile;
  out.options.extractor = std::string(resolve_extractor(out.options.extractor, out.options.source));
  if (out.options.extractor == "truth" && (out.options.analyze || out.options.source.rfind("synthetic", 0) != 0))
    return make_error(ErrorCode::parse_error,
                      "mbasic-encoder: --extractor truth needs the capture pipeline and a synthetic source");
  if ((!out.options.camera_file.empty() || out.options.hfov_deg > 0) && out.options.source.rfind("synthetic", 0) == 0)
    return make_error(ErrorCode::parse_error,
                      "mbasic-encoder: --camera and --hfov describe a real camera; the synthetic camera knows its own");
  if ((!out.options.camera_file.empty() || out.options.hfov_deg > 0) &&
      (out.options.analyze || !out.options.dump_dir.empty()))
    return make_error(
        ErrorCode::parse_error,
        "mbasic-encoder: --camera and --hfov go with the capture pipeline (--analyze prints the image's own points)");
  if ((out.options.json || !out.options.draw_dir.empty()) && !out.options.analyze)
    return make_error(ErrorCode::parse_error, "mbasic-encoder: --json and --draw go with --analyze");
  if (has_lip_contour(out.options.profile) && out.options.extractor != "mesh" &&
      out.options.extractor != "mesh-plain" && out.options.extractor != "truth")
    return make_error(
        ErrorCode::parse_error,
        "mbasic-encoder: --profile 1 needs an extractor that finds the lip contour (mesh or truth), not " +
            out.options.extractor);
  // The irises come from the mesh's eye model and the synthetic camera's truth only.
  const bool finds_irises = out.options.extractor == "mesh" || out.options.extractor == "truth";
  if (eyes == "on" && !finds_irises)
    return make_error(ErrorCode::parse_error,
                      "mbasic-encoder: --eyes on needs an extractor that finds the irises (mesh or truth), not " +
                          out.options.extractor);
  out.options.profile = with_eyes(out.options.profile, eyes == "on" || (eyes == "auto" && finds_irises));
  if (const double q64 = out.options.quant_step * 64; std::abs(q64 - std::round(q64)) > 1e-9)
    return make_error(ErrorCode::parse_error,
                      "mbasic-encoder: --quant must be a multiple of 1/64 px (0.25, 0.5, 1, ...)");
  if (out.options.smooth && out.options.extractor == "truth")
    return make_error(ErrorCode::parse_error,
                      "mbasic-encoder: --smooth smooths the analyzer's points, not the camera's truth");
  out.exit_now = parsed->exit_now;
  out.text = parsed->text;
  return out;
}

}  // namespace mbasic::encoder
