#pragma once
// The decoder daemon's command line. Parsing is pure (argv in, options or a message out) so
// that tests can check every bad flag without starting a process.

#include <optional>
#include <string>
#include <vector>

#include "mbasic/common/params.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic::decoder {

// --pose "yaw=20,pitch=-5,roll=0,x=0,y=0,z=600": degrees and millimetres; missing keys keep
// the defaults (facing the camera at 600 mm).
Result<HeadPose> parse_pose_text(const std::string& text);
// --set PARAM=VALUE,...: base with the named parameters replaced (values in [0, 1]).
Result<SynthesisParams> apply_param_text(const std::string& text, SynthesisParams base);

struct StillOptions {  // --render-expression: one image, no network
  std::string expression;
  std::string pose_text = "z=600";
  std::string set_text;  // --set: parameters over the expression's
  std::string mode = "phong";
  int msaa = 4;  // --msaa: samples a pixel (0: none); a still can afford them
  bool muscles = false;
  bool points = false;
  int width = 640, height = 480;
  double focal_px = 800;
  std::string out = "face.png";
  bool window = false;  // --window: an interactive window instead of a file (--out still
                        // writes the last frame when given)
  int frames = 0;       // --frames: close the window after this many frames (0: never)
  bool out_given = false;
  std::string video;           // --video FILE: an animation (neutral -> expression -> neutral) of --frames frames
  std::string texture;         // --texture FRAME: the speaker's neutral frame
  std::string texture_points;  // --texture-points JSON: its feature points (FEATURE-POINTS.md form)
};

// The display pipeline: control connection to an encoder, media over UDP, render.
struct DaemonOptions {
  std::string connect;               // the encoder's control address HOST:PORT (or --in-band)
  bool in_band = false;              // --in-band: no control channel; the stream's own description starts the session
  std::string janus;                 // --janus URL: watch a Janus mountpoint (implies --in-band)
  std::uint64_t mountpoint = 1;      // --mountpoint ID
  std::string janus_secrets;         // --janus-secrets FILE: relay/janus.sh's secrets.env (API secret, pin)
  int advertise_media_port = 0;      // tell the encoder this port instead of --listen's (a relay or proxy in between)
  std::string key_file;              // the pre-shared key (docs/protocol.md); none: loopback only
  bool insecure = false;             // allow a keyless session with a non-loopback encoder
  std::string multicast_interface;   // the interface (name or IPv4 address) a multicast group is joined on
  std::string render = "offscreen";  // none | offscreen
  std::string mode = "phong";        // wireframe | flat | gouraud | phong | textured
  int msaa = 0;                      // samples a pixel (0: none; 4 costs about 2.8x the render time on llvmpipe)
  std::string view = "framed";       // framed (the face fills the frame) | camera (the encoder's view)
  double fps = 30;                   // render ticks per second (the latest parameters each tick)
  double playout_delay_ms = 33.3;    // how long a packet after a gap waits for the missing one
  std::string video;                 // write the rendered frames to a video file
  std::string frames_dir;            // write every --save-every'th rendered frame as PNG here
  int save_every = 1;
  long frames = 0;              // stop after this many decoded frames (0: until the encoder ends)
  std::string params_out;       // JSON lines: every decoded frame's pose and parameters
  double stats_interval_s = 5;  // a stats line on stderr this often (0: never)
  std::string record;           // --record FILE.pcapng: every received datagram
  bool reconnect = false;       // follow the encoder's next session instead of exiting
  std::string replay;           // --replay CAPTURE: decode a pcap/pcapng file instead of the network
  bool replay_fast = false;     // as fast as possible instead of the capture's pace
  int replay_port = 0;          // only UDP datagrams to this port (0: the first RTP stream's)
};

struct DecoderOptions {
  std::string listen = "127.0.0.1:0";  // UDP address:port to receive on (port 0: any)
  std::string log_level = "info";
  std::string head_mesh, head_annotation;  // --head-model, --head-annotation (default head if empty)
  std::optional<StillOptions> still;
  DaemonOptions daemon;
};

// What main() should do after parsing: run with options, or print text and exit.
struct CommandLineOutcome {
  DecoderOptions options;
  bool exit_now = false;  // --help or --version
  std::string text;       // what to print when exit_now
};

// args excludes argv[0]. Unknown flags and bad values give ErrorCode::parse_error.
Result<CommandLineOutcome> parse_command_line(const std::vector<std::string>& args);

}  // namespace mbasic::decoder
