// mbasic-encoder's capture pipeline: its stages in order, each in its own file under stages/
// with its settings made once from the command line: the network set-up (addresses, key,
// group); the source and its calibration (the speaker's neutral face); the analysis (the
// extractor, or the synthetic camera's truth); the control (decoders connecting, ready, asking
// for key frames); the coding and sending (codec, seal, UDP to every destination, the
// recording, the stream position told over TCP); then the loop over frames that drives them,
// and the summary. One thread, one io_context polled between frames (the analyzer's periodic
// re-detection runs on a worker of its own, as idle work).
#include "daemon.hpp"

#include <chrono>
#include <fstream>

#include <boost/asio/signal_set.hpp>

#include "mbasic/common/log.hpp"
#include "mbasic/encoder/frame_source.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"
#include "stages/analysis.hpp"
#include "stages/calibration.hpp"
#include "stages/frame_loop.hpp"
#include "stages/network.hpp"
#include "stages/roster.hpp"
#include "stages/sending.hpp"

namespace mbasic::encoder {

int run_capture_pipeline(const EncoderOptions& o) {
  const Logger logger("mbasic-encoder",
                      parse_log_level(o.log_level).ok() ? *parse_log_level(o.log_level) : LogLevel::info);
  int code = 0;
  // The network: where decoders connect, the key, the group, the relays.
  auto net = network_setup(o, code);
  if (!net) return fail(net.error(), code);
  const SendingSettings sending = SendingSettings::from(o, !net->send_to.empty());
  auto encoder = protocol::FrameEncoder::create(sending.codec);
  if (!encoder) return fail(encoder.error(), 2);

  // The source, the analysis, and the calibration on the source's first frames.
  auto source = open_source(o.source, source_options(o));
  if (!source) return fail(source.error(), source.error().code == ErrorCode::unavailable ? 8 : 7);
  auto analysis = AnalysisStage::create(AnalysisSettings::from(o));
  if (!analysis) return fail(analysis.error(), 7);
  std::ofstream truth_out;
  if (!o.truth_out.empty()) {
    truth_out.open(o.truth_out);
    if (!truth_out) return fail(make_error(ErrorCode::io_error, "cannot write " + o.truth_out), 6);
  }
  const LoopSettings loop = LoopSettings::from(o, **source);
  auto calibrated = calibrate(**source, *analysis, CalibrationSettings::from(o));
  if (!calibrated) return fail(calibrated.error(), 8);
  analysis->reset();
  // A file or the synthetic camera streams its calibration frames too (they are the start of
  // its content); a camera's are stale by the time decoders are there: it streams live.
  logger.log(LogLevel::info, "calibrated on %zu frames%s", calibrated->held.size(),
             (*source)->live() ? "; a camera: streaming from its next frame" : "; they are streamed first");

  // The control: the session, the media socket, the decoders' roster.
  boost::asio::io_context io;
  const transport::ControlServer::Config cfg = session_config(o, *net, calibrated->calibration);
  const auto& group = net->group;
  auto sender = transport::MediaSender::open(io, group.value_or(net->listen), o.multicast_ttl, net->group_interface);
  if (!sender) return fail(sender.error(), 9);
  if (group) sender->add_destination(*group);
  for (const auto& to : net->send_to) sender->add_destination(to);
  DecoderRoster roster(logger, group, *sender, *encoder);
  auto server = transport::ControlServer::start(io, cfg, roster.callbacks());
  if (!server) return fail(server.error(), 9);
  logger.log(LogLevel::info, "%s, control on %s, ssrc %08x, %s, media %s", (*source)->description().c_str(),
             (*server)->local_endpoint().to_string().c_str(), cfg.params.ssrc,
             net->psk ? "authenticated" : "unauthenticated",
             (group ? "to multicast group " + group->to_string() : std::string("unicast to each decoder"))
                 .append(net->send_to.empty() ? "" : " and to --send-to")
                 .c_str());

  // The coding and sending.
  auto sent = start_sending(sending, cfg, net->psk, *encoder, *sender, **server, logger, code);
  if (!sent) return fail(sent.error(), code);
  StreamSender& stream = *sent->stream;

  bool stopping = false;
  boost::asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&](const boost::system::error_code& ec, int) {
    if (!ec) stopping = true;
  });
  // Not the handshake's end: a decoder joins a multicast group only when the session
  // parameters arrive, and the first (key) frame could miss it.
  while (!stopping && static_cast<int>(roster.ready()) < o.wait_decoders) io.run_for(std::chrono::milliseconds(20));

  // The loop, then what waits, the goodbyes (a moment to leave) and the summary.
  const LoopCounters n =
      run_frames({loop, logger, **source, calibrated->held, *analysis, stream, roster, io, truth_out, stopping});
  for (const auto& done : stream.flush())
    if (truth_out) truth_out << done.dump() << "\n";
  (*server)->stop();
  io.run_for(std::chrono::milliseconds(100));
  const nlohmann::json summary = summary_of(n, stream, *sender, roster, loop.fps);
  if (truth_out) truth_out << summary.dump() << "\n";
  logger.log(LogLevel::info, "%s", summary.dump().c_str());
  return 0;
}

}  // namespace mbasic::encoder
