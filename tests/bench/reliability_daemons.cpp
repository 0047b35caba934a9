// mbasic-bench reliability, the scenarios on the daemons themselves (no harness between
// them): restarts, a CPU hog, a soak, many decoders with one stalled, a camera that vanishes.
// Each reads the encoders' --truth-out and the decoders' --params-out: a decoded frame is
// exact when its state hash is the encoder's for that frame.
#include <csignal>
#include <string>
#include <vector>

#include "reliability_run.hpp"

namespace mbasic::bench::reliability {
namespace {

// The encoder's default --key-interval: "within one key interval" is this long.
constexpr double kKeyIntervalMs = 1000;
constexpr auto kStartTimeout = std::chrono::seconds(60);

Row failed(Row row, const std::string& why) {
  row.result = {{"error", why}};
  row.pass = false;
  return row;
}

// --- Restarts ---------------------------------------------------------------------------

// The restarts' starting point: an encoder of `frames` frames listening, a decoder in its
// session, two seconds of the stream decoded. Nothing when one did not start (`why`).
struct Streaming {
  testing::Process *encoder = nullptr, *decoder = nullptr;
};
std::optional<Streaming> streaming(Run& run, const std::string& encoder, int frames, const std::string& decoder,
                                   const std::vector<std::string>& decoder_extra, std::string& why) {
  Streaming p;
  p.encoder = run.encoder(encoder, frames);
  if (!p.encoder->wait_for_err("control on ", kStartTimeout)) return why = "the encoder did not listen", std::nullopt;
  p.decoder = run.decoder(decoder, decoder_extra);
  if (!p.decoder->wait_for_err("established", kStartTimeout)) return why = "the decoder did not connect", std::nullopt;
  sleep_ms(2000);
  return p;
}

// The decoder killed (SIGKILL: no Bye) mid-stream and started again: exact output from the
// new one within a key interval of its start (the encoder sends a newcomer a key frame).
Row decoder_restart() {
  Row row{"restart_decoder", "the decoder killed (SIGKILL) after 2 s and started again", nullptr, false};
  Run run("restart_decoder");
  std::string why;
  const auto pair = streaming(run, "enc", 30 * 8, "first", {}, why);
  if (!pair) return failed(row, why);
  auto *enc = pair->encoder, *first = pair->decoder;
  first->signal(SIGKILL);
  first->wait();
  const std::int64_t restarted = now_us();
  auto* second = run.decoder("second");
  const auto [re, rd, sent, frames] = finish(run, *enc, "enc", *second, "second");
  const auto recovery = exact_after(frames, restarted);
  const auto summary = summary_in(rd.err);
  row.result = {{"recovery_ms", ms_or_null(recovery)},
                {"decoded_after_restart", frames.size()},
                {"lost", summary.is_object() ? summary["lost"] : nlohmann::json(nullptr)},
                {"encoder_exit", re.exit_code},
                {"decoder_exit", rd.exit_code}};
  row.pass = re.exit_code == 0 && rd.exit_code == 0 && recovery && *recovery <= kKeyIntervalMs && summary.is_object() &&
             summary["lost"] == 0;
  return row;
}

// The encoder killed mid-stream and started again on the same port (a new SSRC and session
// nonce); the decoder runs with --reconnect, as its systemd unit does. Exact output from the
// new session within a key interval of the new encoder listening; `both` kills and restarts
// the decoder too.
Row encoder_restart(bool both) {
  Row row{both ? "restart_both" : "restart_encoder",
          both ? "both daemons killed (SIGKILL) after 2 s and started again"
               : "the encoder killed (SIGKILL) after 2 s and started again",
          nullptr, false};
  Run run(row.name);
  std::string why;
  const auto pair = streaming(run, "first", 30 * 20, "dec", {"--reconnect"}, why);
  if (!pair) return failed(row, why);
  auto *first = pair->encoder, *dec = pair->decoder;
  first->signal(SIGKILL);
  if (both) dec->signal(SIGKILL);
  first->wait();
  const std::int64_t restarted = now_us();
  std::string params_name = "dec";
  if (both) {
    dec->wait();
    params_name = "dec2";
    dec = run.decoder(params_name, {"--reconnect"});  // before the encoder: it waits for it
  }
  auto* second = run.encoder("second", 30 * 5);
  if (!second->wait_for_err("control on ", kStartTimeout)) return failed(row, "the restarted encoder did not listen");
  const std::int64_t listening = now_us();
  const auto [re, rd, sent, frames] = finish(run, *second, "second", *dec, params_name, true);
  const auto recovery = exact_after(frames, listening);
  const auto from_restart = exact_after(frames, restarted);
  const std::size_t sessions = count(rd.err, "established");
  row.result = {{"recovery_ms", ms_or_null(recovery)},
                {"from_restart_ms", ms_or_null(from_restart)},
                {"sessions", sessions},
                {"decoded_from_new_session", frames.size()},
                {"encoder_exit", re.exit_code},
                {"decoder_exit", rd.exit_code}};
  row.pass =
      re.exit_code == 0 && rd.exit_code == 0 && recovery && *recovery <= kKeyIntervalMs && sessions == (both ? 1u : 2u);
  return row;
}

// The encoder stopped (SIGSTOP) for 12 s and continued: no FIN, no RST, the connection just
// goes quiet, as when a capture PC hangs or loses power. The decoder (--reconnect) declares
// it gone after 10 s without an answer to its reports, connects again, and is exact within a
// key interval of the encoder's return.
Row encoder_stalled() {
  Row row{"restart_encoder_stalled", "the encoder stopped (SIGSTOP) for 12 s, then continued (SIGCONT)", nullptr,
          false};
  Run run(row.name);
  std::string why;
  const auto pair = streaming(run, "enc", 30 * 20, "dec", {"--reconnect"}, why);
  if (!pair) return failed(row, why);
  auto *enc = pair->encoder, *dec = pair->decoder;
  enc->signal(SIGSTOP);
  const std::int64_t stopped = now_us();
  const bool noticed = dec->wait_for_err("encoder silent", std::chrono::seconds(15));
  const double noticed_ms = (now_us() - stopped) / 1000.0;
  sleep_ms(std::max(0.0, 12000 - (now_us() - stopped) / 1000.0));  // the stall lasts 12 s in all
  enc->signal(SIGCONT);
  const std::int64_t resumed = now_us();
  const auto [re, rd, sent, frames] = finish(run, *enc, "enc", *dec, "dec", true);
  std::vector<DecodedFrame> fresh;  // frames captured after the encoder's return
  for (const auto& f : frames)
    if (f.capture_us >= resumed) fresh.push_back(f);
  const auto recovery = exact_after(fresh, resumed);
  const std::size_t sessions = count(rd.err, "established");
  row.result = {{"decoder_noticed", noticed}, {"noticed_after_ms", noticed_ms}, {"recovery_ms", ms_or_null(recovery)},
                {"sessions", sessions},       {"encoder_exit", re.exit_code},   {"decoder_exit", rd.exit_code}};
  row.pass =
      re.exit_code == 0 && rd.exit_code == 0 && noticed && sessions == 2 && recovery && *recovery <= kKeyIntervalMs;
  return row;
}

// --- Load -------------------------------------------------------------------------------

// Both cores busy with a CPU hog (two busy shells at the daemons' priority) while the pair
// streams at 30 fps. No queue may build up: a frame's latency stays bounded under the hog,
// and the latency is back within 1 s of its end ("normal": p99 at most twice the p99 before,
// or 5 ms more).
Row starvation(bool long_run) {
  const double hog_s = long_run ? 30 : 5;
  Row row{"starvation", "two CPU hogs (one per core) for " + std::to_string(static_cast<int>(hog_s)) + " s", nullptr,
          false};
  Run run("starvation");
  auto* enc = run.encoder("enc", static_cast<int>(30 * (hog_s + 9)));
  if (!enc->wait_for_err("control on ", kStartTimeout)) return failed(row, "the encoder did not listen");
  auto* dec = run.decoder("dec");
  if (!dec->wait_for_err("established", kStartTimeout)) return failed(row, "the decoder did not connect");
  const std::int64_t established = now_us();
  sleep_ms(3000);
  const std::int64_t hog_start = now_us();
  {
    testing::Process hog1("/bin/sh", {"-c", "while :; do :; done"}), hog2("/bin/sh", {"-c", "while :; do :; done"});
    sleep_ms(hog_s * 1000);
  }  // the hogs killed here
  const std::int64_t hog_end = now_us();
  const auto [re, rd, sent, frames] = finish(run, *enc, "enc", *dec, "dec");
  const auto before = latencies(frames, established + 500000, hog_start),
             during = latencies(frames, hog_start, hog_end), after = latencies(frames, hog_end + 1000000, now_us());
  const double p99_before = percentile(before, 0.99), p99_after = percentile(after, 0.99),
               max_during = percentile(during, 1.0);
  std::size_t sent_during = 0;
  for (const auto& [ts, f] : sent) sent_during += f.capture_us >= hog_start && f.capture_us < hog_end ? 1 : 0;
  row.result = {{"latency_p99_before_ms", p99_before}, {"latency_p99_during_ms", percentile(during, 0.99)},
                {"latency_max_during_ms", max_during}, {"latency_p99_after_ms", p99_after},
                {"frames_sent_during", sent_during},   {"frames_decoded_during", during.size()},
                {"encoder_exit", re.exit_code},        {"decoder_exit", rd.exit_code}};
  row.pass = re.exit_code == 0 && rd.exit_code == 0 && !before.empty() && !after.empty() && !during.empty() &&
             max_during < 1000 && p99_after <= std::max(2 * p99_before, p99_before + 5);
  return row;
}

// The pair for a minute (ten with --long) at 30 fps, the encoder's clock 0.1% fast and the
// decoder's render clock 0.1% slow, rendering offscreen. p99 latency flat (the last window
// within 20% of the first, or kLatencyNoiseMs), resident memory growth under 2 MB in each
// daemon after a 10 s warm-up, nothing lost on the clean link. The growth is split into heap
// (anonymous: the allocator, or a leak) and file-backed pages (code and data first touched).
Row soak(bool long_run) {
  // A p99 of a few hundred frames at 1-5 ms is the machine's noise: idle here, 10 s windows'
  // p99 ranged 1.2-4.7 ms within one run. A queue that grows adds tens of ms.
  constexpr double kLatencyNoiseMs = 5.0;
  const int seconds = long_run ? 600 : 30, window_s = long_run ? 60 : 10;
  Row row{"soak", std::to_string(seconds) + " s at 30 fps, sender clock +0.1%, receiver's -0.1%", nullptr, false};
  Run run("soak");
  auto* enc = run.encoder("enc", static_cast<int>(30.03 * seconds), {"--fps", "30.03"});
  if (!enc->wait_for_err("control on ", kStartTimeout)) return failed(row, "the encoder did not listen");
  auto* dec = run.decoder("dec", {"--fps", "29.97", "--render", "offscreen"});
  if (!dec->wait_for_err("established", kStartTimeout)) return failed(row, "the decoder did not connect");
  const std::int64_t start = now_us();
  Footprint enc_warm, dec_warm, enc_last, dec_last;
  while (!enc->poll()) {
    const Footprint e = footprint(enc->pid()), d = footprint(dec->pid());
    if (e.rss_kb < 0) break;
    if (now_us() - start < 10000000) enc_warm = e, dec_warm = d;
    else enc_last = e, dec_last = d;
    sleep_ms(1000);
  }
  const std::int64_t end = now_us();
  const auto [re, rd, sent, frames] = finish(run, *enc, "enc", *dec, "dec");
  const std::int64_t window_us = std::int64_t{window_s} * 1000000;
  const double first = percentile(latencies(frames, start + 5000000, start + 5000000 + window_us), 0.99),
               last = percentile(latencies(frames, end - window_us, end), 0.99);
  std::vector<double> by_window;  // p99 of each window, for the row's reader
  for (std::int64_t at = start; at + window_us <= end; at += window_us)
    by_window.push_back(percentile(latencies(frames, at, at + window_us), 0.99));
  const long enc_growth = enc_last.rss_kb - enc_warm.rss_kb, dec_growth = dec_last.rss_kb - dec_warm.rss_kb;
  const auto summary = summary_in(rd.err);
  row.result = {{"latency_p99_first_ms", first},
                {"latency_p99_last_ms", last},
                {"latency_p99_by_window_ms", by_window},
                {"encoder_rss_kb",
                 {{"warm", enc_warm.rss_kb},
                  {"end", enc_last.rss_kb},
                  {"anon_growth", enc_last.anon_kb - enc_warm.anon_kb},
                  {"file_growth", enc_last.file_kb - enc_warm.file_kb}}},
                {"decoder_rss_kb",
                 {{"warm", dec_warm.rss_kb},
                  {"end", dec_last.rss_kb},
                  {"anon_growth", dec_last.anon_kb - dec_warm.anon_kb},
                  {"file_growth", dec_last.file_kb - dec_warm.file_kb}}},
                {"sent", sent.size()},
                {"decoded", frames.size()},
                {"lost", summary.is_object() ? summary["lost"] : nlohmann::json(nullptr)},
                {"encoder_exit", re.exit_code},
                {"decoder_exit", rd.exit_code}};
  row.pass = re.exit_code == 0 && rd.exit_code == 0 && first > 0 &&
             last <= std::max(1.2 * first, first + kLatencyNoiseMs) && enc_growth < 2048 && dec_growth < 2048 &&
             enc_last.rss_kb > 0 && frames.size() == sent.size() && summary.is_object() && summary["lost"] == 0;
  return row;
}

// --- Many decoders ----------------------------------------------------------------------

// `n` decoders (unicast copies, or one multicast group on lo), the first stopped (SIGSTOP)
// once it has decoded a second of the stream: every other one decodes every frame.
Row many_decoders(int n, bool multicast, bool long_run) {
  const std::string name = std::string("many_decoders_") + std::to_string(n) + (multicast ? "_multicast" : "_unicast");
  Row row{name,
          std::to_string(n) + (multicast ? " decoders of a multicast group" : " unicast decoders") +
              ", one stopped (SIGSTOP)",
          nullptr, false};
  Run run(name);
  const int frames = 30 * (long_run ? 60 : 6);
  std::vector<std::string> enc_extra = {"--wait-decoders", std::to_string(n)}, dec_extra;
  if (multicast) {
    enc_extra.insert(enc_extra.end(), {"--multicast", "239.255.71.9:" + std::to_string(testing::free_udp_port()),
                                       "--multicast-interface", "127.0.0.1"});
    dec_extra = {"--multicast-interface", "lo"};
  }
  auto* enc = run.encoder("enc", frames, enc_extra);
  if (!enc->wait_for_err("control on ", kStartTimeout)) return failed(row, "the encoder did not listen");
  std::vector<testing::Process*> decs;
  for (int k = 0; k < n; ++k) decs.push_back(run.decoder("dec" + std::to_string(k), dec_extra));
  // The first decoder stalls once it has a second of the stream.
  const auto deadline = std::chrono::steady_clock::now() + kStartTimeout;
  while (read_lines(run.params("dec0")).size() < 30 && std::chrono::steady_clock::now() < deadline && !enc->poll())
    sleep_ms(50);
  decs[0]->signal(SIGSTOP);
  const std::int64_t stalled = now_us();
  const auto re = enc->wait();
  const std::int64_t ended = now_us();
  decs[0]->signal(SIGCONT);
  int complete = 0, exits_ok = 0;
  std::vector<nlohmann::json> others;
  for (int k = 1; k < n; ++k) {
    const auto rd = decs[k]->wait();
    const auto s = summary_in(rd.err);
    const bool all = s.is_object() && s["decoded"] == frames && s["lost"] == 0 && s["rejected"] == 0;
    complete += all ? 1 : 0;
    exits_ok += rd.exit_code == 0 ? 1 : 0;
    if (!all && others.size() < 3) others.push_back(s);
  }
  decs[0]->signal(SIGTERM);
  decs[0]->wait();
  const auto encoder_summary = summary_in(re.err);
  // The encoder kept its pace: the stall cost the others nothing (at most a second late).
  const double streamed_s = (ended - stalled) / 1e6, expected_s = (frames - 30) / 30.0;
  row.result = {{"others_with_every_frame", complete},
                {"others", n - 1},
                {"stream_after_stall_s", streamed_s},
                {"encoder_sent", encoder_summary.is_object() ? encoder_summary["sent"] : nlohmann::json(nullptr)},
                {"incomplete_examples", others},
                {"encoder_exit", re.exit_code}};
  row.pass = re.exit_code == 0 && complete == n - 1 && exits_ok == n - 1 && streamed_s <= expected_s + 1.0;
  return row;
}

// --- The camera -------------------------------------------------------------------------

// /dev/video0 (the V4L2 shim) vanishes after 90 frames and comes back 1.5 s later: the
// encoder reopens it, the session stays (one), and the decoder is exact again within a key
// interval of the first frame after the gap.
Row camera_vanishes() {
  Row row{"camera_vanishes", "the V4L2 device unplugged after every 90 frames, back 1.5 s later", nullptr, false};
  Run run("camera_vanishes");
  auto* enc =
      run.encoder("enc", 240, {"--source", "v4l2:/dev/video0", "--pixel-format", "MJPG", "--calibration-frames", "5"},
                  {std::string("LD_PRELOAD=") + MBASIC_V4L2_SHIM, "ASAN_OPTIONS=verify_asan_link_order=0",
                   std::string("MBASIC_SHIM_IMAGE=") + MBASIC_TEST_DATA + "/camera/synthetic_talk_0.png",
                   "MBASIC_SHIM_UNPLUG_AFTER=90", "MBASIC_SHIM_REPLUG_MS=1500"});
  if (!enc->wait_for_err("control on ", kStartTimeout))
    return failed(row, "the encoder did not listen: " + enc->err_so_far().substr(0, 300));
  auto* dec = run.decoder("dec");
  const auto [re, rd, sent, frames] = finish(run, *enc, "enc", *dec, "dec");
  // The gap: the longest pause between frames the encoder sent.
  std::vector<std::int64_t> captures;
  for (const auto& t : read_lines(run.truth("enc")))
    if (sent_frame(t)) captures.push_back(t.at("capture_us").get<std::int64_t>());
  std::int64_t gap_us = 0, back_us = 0;
  for (std::size_t k = 1; k < captures.size(); ++k)
    if (captures[k] - captures[k - 1] > gap_us) gap_us = captures[k] - captures[k - 1], back_us = captures[k];
  const auto recovery = exact_after(frames, back_us);
  const std::size_t sessions = count(rd.err, "established");
  const bool said_gone = re.err.find("unplugged") != std::string::npos,
             said_back = re.err.find("frames again from") != std::string::npos;
  row.result = {{"gap_ms", gap_us / 1000.0},   {"recovery_ms", ms_or_null(recovery)},
                {"sessions", sessions},        {"sent", captures.size()},
                {"decoded", frames.size()},    {"logged_gone", said_gone},
                {"logged_back", said_back},    {"encoder_exit", re.exit_code},
                {"decoder_exit", rd.exit_code}};
  row.pass = re.exit_code == 0 && rd.exit_code == 0 && gap_us >= 1000000 && recovery && *recovery <= kKeyIntervalMs &&
             sessions == 1 && said_gone && said_back && frames.size() == captures.size();
  return row;
}

}  // namespace

std::vector<Row> restart_rows(bool) {
  return {decoder_restart(), encoder_restart(false), encoder_restart(true), encoder_stalled()};
}

std::vector<Row> load_rows(bool long_run) { return {starvation(long_run), soak(long_run)}; }

std::vector<Row> many_decoder_rows(bool long_run) {
  return {many_decoders(16, false, long_run), many_decoders(32, true, long_run)};
}

std::vector<Row> camera_rows(bool) { return {camera_vanishes()}; }

}  // namespace mbasic::bench::reliability
