#pragma once
// The encoder daemon's command line. Parsing is pure (argv in, options or a message out) so
// that tests can check every bad flag without starting a process.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "mbasic/common/result.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "mbasic/protocol/frame_codec.hpp"

namespace mbasic::encoder {

struct EncoderOptions {
  // synthetic[:SCRIPT] (talk, expressions, head-turn, mixed, or a script file) |
  // images:DIR|GLOB | file:PATH | gst:PIPELINE | v4l2:DEVICE (frame_source.hpp)
  std::string source = "synthetic";
  int width = 640, height = 480;
  double fps = 30;
  std::string pixel_format = "YUYV";  // v4l2
  std::string extractor =
      "auto";  // auto (resolved after parsing) | mesh | mesh-plain | pfpe | pfpe-paper | dlib | pfpe+dlib | truth
  bool no_tracking = false;  // a full detection on every frame
  // A real camera's intrinsics (camera_intrinsics.hpp): --camera FILE (OpenCV's calibration
  // file) or --hfov DEG; neither: a focal length of one frame width (about 53 degrees).
  std::string camera_file;
  double hfov_deg = 0;
  int no_face_skip = 4;  // the capture pipeline: FaceSearchPacer's max_skip (0: search every frame)
  // --analyze: run the analyzer over the source and exit (no network); --json prints one
  // line per frame (../shared/FEATURE-POINTS.md form); --draw DIR writes the frames with
  // their points.
  bool analyze = false;
  bool json = false;
  std::string draw_dir;
  bool smooth = false;       // One Euro filter on the points (--analyze of a video, and the capture pipeline)
  std::string list_formats;  // --list-formats DEVICE: print the V4L2 formats and exit
  // The capture pipeline (the default when neither --analyze nor --dump is given).
  std::string control = "127.0.0.1:5005";  // TCP address decoders connect to
  std::string key_file;                    // pre-shared key; none: loopback decoders only
  bool insecure = false;                   // allow keyless sessions beyond loopback
  // --multicast GROUP:PORT: one stream to a group that every decoder joins (instead of a
  // unicast copy to each); --multicast-ttl hops; --multicast-interface NAME|IPV4 goes out of.
  std::string multicast;
  int multicast_ttl = 1;
  std::string multicast_interface;
  std::vector<std::string> send_to;  // --send-to HOST:PORT: also always to these (a relay's ingest port)
  double carousel_kbps = 0;          // --carousel-kbps: the neutral frame in band, at this rate (0: not in band)
  double describe_every_s =
      -1;  // --describe-every: the stream's description in band (-1: the key interval with --send-to, else never)
  double quant_step = protocol::CodecSettings{}.quant_step_px;  // px
  double rd_lambda =
      protocol::CodecSettings{}.rd_lambda;  // --rd-lambda: squared steps a bit is worth (the residuals' choice)
  unsigned codec_version = protocol::kCodecVersion;  // --codec-version: the payload bitstream, 1 or 2
  int frames_per_packet = 1;                         // --frames-per-packet: frames joined in one datagram
  double key_interval_s = 1.0;
  // --profile (the lip contour) and --eyes (the irises): which points travel, the two
  // extensions' bits (docs/protocol.md section 7).
  PointProfile profile = PointProfile::paper;
  double rate_kbps = 0;        // --rate-kbps: hold this payload rate by moving --quant (0: off)
  int tag_bits = 128;          // --tag-bits: the datagrams' tag, 128 or 80
  int wait_decoders = 0;       // start capturing once this many decoders are connected
  bool no_pace = false;        // do not pace a file or synthetic source to its frame rate
  int calibration_frames = 5;  // frames whose median points are the speaker's neutral
  std::string truth_out;       // JSON lines per captured frame (capture time, analysis, ground truth)
  double stats_interval_s = 5;
  std::string record;  // --record FILE.pcapng: every sent datagram
  // --first-sequence N: the stream's first extended sequence number (tests of the rollover;
  // default: a random one in the first cycle).
  std::optional<std::uint64_t> first_sequence;
  bool send_neutral_frame = true;  // the first frame with a face, as JPEG, for texture mapping
  std::string log_level = "info";
  // --dump DIR: write N frames of the source with their ground truth and exit (no network).
  std::string dump_dir;
  int frames = 30;  // --dump; for --analyze of an endless source, a frame limit (0: all)
  bool frames_given = false;
  std::uint32_t seed = 1;
  bool cluttered = false;
  double noise = 0;
  std::string synthetic_head;  // --synthetic-head: the head the synthetic camera films
};

// What main() should do after parsing: run with options, or print text and exit.
struct CommandLineOutcome {
  EncoderOptions options;
  bool exit_now = false;  // --help or --version
  std::string text;       // what to print when exit_now
};

// The frame source's part of the options.
SourceOptions source_options(const EncoderOptions& options);

// args excludes argv[0]. Unknown flags and bad values give ErrorCode::parse_error.
Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args);

}  // namespace mbasic::encoder
