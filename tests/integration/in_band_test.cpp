// A stream that describes itself: the encoder's --send-to and --describe-every, the decoder's
// --in-band (no control channel, as a viewer behind a relay). Real processes, real sockets:
// every frame exact (the decoder's state hash against the encoder's at the same timestamp),
// a late joiner, a viewer with the wrong key, a forger at the viewer's port, a restart, and
// the flags' clear refusals.
#include <algorithm>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "free_port.hpp"
#include "process.hpp"
#include "stream_lines.hpp"

namespace {

namespace fs = std::filesystem;
using mbasic::testing::agreement;
using mbasic::testing::Agreement;
using mbasic::testing::json_lines;
using mbasic::testing::Process;
using mbasic::testing::ProcessOutcome;
using mbasic::testing::summary_of;
const auto write_key = mbasic::testing::write_key_file;

const std::string kBin = MBASIC_BIN_DIR;

std::string scratch(const std::string& name) { return (mbasic::testing::scratch_dir() / name).string(); }

std::vector<std::string> encoder_args(const std::string& key, int frames, const std::vector<std::string>& send_to,
                                      const std::string& out) {
  std::vector<std::string> a = {
      "--source", "synthetic:talk",   "--frames", std::to_string(frames), "--control", "127.0.0.1:0", "--key",
      key,        "--stats-interval", "0",        "--truth-out",          out};
  for (const auto& to : send_to) a.insert(a.end(), {"--send-to", to});
  return a;
}

std::vector<std::string> viewer_args(const std::string& key, std::uint16_t port, const std::string& out,
                                     int stop_after) {
  std::vector<std::string> a = {"--in-band",
                                "--listen",
                                "127.0.0.1:" + std::to_string(port),
                                "--key",
                                key,
                                "--render",
                                "none",
                                "--stats-interval",
                                "0",
                                "--params-out",
                                out};
  if (stop_after > 0) a.insert(a.end(), {"--stop-after", std::to_string(stop_after)});
  return a;
}

TEST(InBand, AViewerStartsFromTheStreamsDescriptionAndDecodesEveryFrameExactly) {
  const std::string key = write_key("inband1", '3');
  const auto port = mbasic::testing::free_udp_port();
  Process viewer(kBin + "/mbasic-decoder", viewer_args(key, port, scratch("ib1_dec.jsonl"), 60));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // its socket open
  const ProcessOutcome enc = mbasic::testing::run_process(
      kBin + "/mbasic-encoder", encoder_args(key, 60, {"127.0.0.1:" + std::to_string(port)}, scratch("ib1_enc.jsonl")));
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  const ProcessOutcome v = viewer.wait();
  ASSERT_EQ(v.exit_code, 0) << v.err;
  EXPECT_NE(v.err.find("session from the stream's description"), std::string::npos) << v.err;
  const Agreement a = agreement(scratch("ib1_enc.jsonl"), scratch("ib1_dec.jsonl"));
  EXPECT_EQ(a.decoded, 60);
  EXPECT_EQ(a.exact, 60);
  EXPECT_TRUE(a.first_is_key);
  // A description before each key frame (two seconds: two), in the wire's count; the viewer
  // counts the one inside its session and no loss for the sequence numbers it took.
  const auto es = summary_of(enc.err), vs = summary_of(v.err);
  ASSERT_TRUE(es.is_object() && vs.is_object()) << enc.err << v.err;
  EXPECT_EQ(es["description_datagrams"], 2);
  EXPECT_EQ(es["datagrams"], 62);
  EXPECT_GT(es["description_bytes"].get<int>(), 100);
  EXPECT_EQ(es["wire_bytes"].get<int>() - es["description_bytes"].get<int>(),
            es["payload_bytes"].get<int>() + 60 * (12 + 16));  // each frame's RTP header and tag
  EXPECT_EQ(vs["lost"], 0);
  EXPECT_EQ(vs["rejected"], 0);
  EXPECT_EQ(vs["descriptions"], 1);
}

// A viewer that joins a running stream starts at its next key frame (described just before).
TEST(InBand, ALateJoinerStartsAtTheNextKeyFrame) {
  const std::string key = write_key("inband2", '4');
  const auto port = mbasic::testing::free_udp_port();
  Process enc(kBin + "/mbasic-encoder",
              encoder_args(key, 150, {"127.0.0.1:" + std::to_string(port)}, scratch("ib2_enc.jsonl")));
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  std::this_thread::sleep_for(std::chrono::milliseconds(1300));
  const ProcessOutcome v =
      mbasic::testing::run_process(kBin + "/mbasic-decoder", viewer_args(key, port, scratch("ib2_dec.jsonl"), 30));
  ASSERT_EQ(v.exit_code, 0) << v.err;
  const ProcessOutcome e = enc.wait();
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const Agreement a = agreement(scratch("ib2_enc.jsonl"), scratch("ib2_dec.jsonl"));
  EXPECT_EQ(a.decoded, 30);
  EXPECT_EQ(a.exact, 30);
  EXPECT_TRUE(a.first_is_key);
  const auto vs = summary_of(v.err);
  EXPECT_EQ(vs["rejected"], 0);  // what came before the description waited for nothing: not refused
}

// Two encoders send to one viewer's port: the one with the viewer's key is decoded exactly,
// the other (a forger, to this viewer) is refused datagram by datagram and moves nothing. A
// viewer with the wrong key sees nothing at all.
TEST(InBand, TheWrongKeySeesNothingAndAForgerMovesNothing) {
  const std::string right = write_key("inband3a", '5'), wrong = write_key("inband3b", '6');
  const auto port = mbasic::testing::free_udp_port(), other = mbasic::testing::free_udp_port();
  Process viewer(kBin + "/mbasic-decoder", viewer_args(right, port, scratch("ib3_dec.jsonl"), 90));
  Process blind(kBin + "/mbasic-decoder", viewer_args(wrong, other, scratch("ib3_blind.jsonl"), 0));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  Process forger(kBin + "/mbasic-encoder",
                 encoder_args(wrong, 120, {"127.0.0.1:" + std::to_string(port)}, scratch("ib3_forger.jsonl")));
  const ProcessOutcome enc = mbasic::testing::run_process(
      kBin + "/mbasic-encoder",
      encoder_args(right, 90, {"127.0.0.1:" + std::to_string(port), "127.0.0.1:" + std::to_string(other)},
                   scratch("ib3_enc.jsonl")));
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  const ProcessOutcome v = viewer.wait();
  ASSERT_EQ(v.exit_code, 0) << v.err;
  forger.signal(SIGINT);
  (void)forger.wait();
  blind.signal(SIGTERM);
  const ProcessOutcome b = blind.wait();
  EXPECT_EQ(b.exit_code, 0) << b.err;
  const Agreement a = agreement(scratch("ib3_enc.jsonl"), scratch("ib3_dec.jsonl"));
  EXPECT_EQ(a.decoded, 90);
  EXPECT_EQ(a.exact, 90);
  const auto vs = summary_of(v.err), bs = summary_of(b.err);
  EXPECT_GT(vs["rejected"].get<int>(), 0) << v.err;  // the forger's datagrams
  EXPECT_EQ(vs["lost"], 0);
  EXPECT_EQ(bs["decoded"], 0) << b.err;
  EXPECT_GT(bs["rejected"].get<int>(), 0) << b.err;  // its descriptions, refused
  EXPECT_NE(b.err.find("stream description refused"), std::string::npos) << b.err;
}

// An encoder restart is a new stream (SSRC, nonce, key): its description starts a new session.
TEST(InBand, AViewerFollowsARestartedEncoder) {
  const std::string key = write_key("inband4", '7');
  const auto port = mbasic::testing::free_udp_port();
  Process viewer(kBin + "/mbasic-decoder", viewer_args(key, port, scratch("ib4_dec.jsonl"), 50));
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  for (int i = 0; i < 2; ++i) {
    const ProcessOutcome e = mbasic::testing::run_process(
        kBin + "/mbasic-encoder", encoder_args(key, 30, {"127.0.0.1:" + std::to_string(port)},
                                               scratch("ib4_enc" + std::to_string(i) + ".jsonl")));
    ASSERT_EQ(e.exit_code, 0) << e.err;
  }
  const ProcessOutcome v = viewer.wait();
  ASSERT_EQ(v.exit_code, 0) << v.err;
  std::size_t sessions = 0;
  for (auto at = v.err.find("session from the stream's description"); at != std::string::npos;
       at = v.err.find("session from", at + 1))
    ++sessions;
  EXPECT_EQ(sessions, 2u) << v.err;
  EXPECT_NE(v.err.find("\"decoded\":50"), std::string::npos) << v.err;
}

// The neutral frame (the texture) on its slow carousel: a viewer with no control channel
// gets the speaker's face too, once the round is whole.
TEST(InBand, TheNeutralFrameComesRoundTheCarousel) {
  const std::string key = write_key("inband6", '9');
  const auto port = mbasic::testing::free_udp_port();
  auto args = viewer_args(key, port, scratch("ib6_dec.jsonl"), 120);
  args[std::find(args.begin(), args.end(), "none") - args.begin()] = "offscreen";
  args.insert(args.end(), {"--render-mode", "textured"});
  Process viewer(kBin + "/mbasic-decoder", args);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  auto enc_args = encoder_args(key, 150, {"127.0.0.1:" + std::to_string(port)}, scratch("ib6_enc.jsonl"));
  enc_args.insert(enc_args.end(), {"--carousel-kbps", "400"});  // a round in about a second
  const ProcessOutcome enc = mbasic::testing::run_process(kBin + "/mbasic-encoder", enc_args);
  ASSERT_EQ(enc.exit_code, 0) << enc.err;
  const ProcessOutcome v = viewer.wait();
  ASSERT_EQ(v.exit_code, 0) << v.err;
  const auto es = summary_of(enc.err), vs = summary_of(v.err);
  EXPECT_GT(es["carousel_datagrams"].get<int>(), 5) << enc.err;
  EXPECT_GE(vs["neutral_frames"].get<int>(), 1) << v.err;
  EXPECT_EQ(vs["textured"], true) << v.err;
  EXPECT_EQ(vs["rejected"], 0);
  EXPECT_EQ(vs["lost"], 0);
  const Agreement a = agreement(scratch("ib6_enc.jsonl"), scratch("ib6_dec.jsonl"));
  EXPECT_EQ(a.decoded, 120);
  EXPECT_EQ(a.exact, 120);
}

TEST(InBand, FlagsAreCheckedAndClear) {
  const std::string key = write_key("inband5", '8');
  const auto dec = [](std::vector<std::string> args) {
    return mbasic::testing::run_process(kBin + "/mbasic-decoder", args);
  };
  const auto enc = [](std::vector<std::string> args) {
    args.insert(args.begin(),
                {"--source", "synthetic:talk", "--frames", "5", "--control", "127.0.0.1:0", "--stats-interval", "0"});
    return mbasic::testing::run_process(kBin + "/mbasic-encoder", args);
  };
  EXPECT_EQ(dec({"--in-band", "--connect", "127.0.0.1:5000"}).exit_code, 2);
  EXPECT_EQ(dec({"--in-band", "--reconnect"}).exit_code, 2);
  // In band, a keyless viewer on a LAN address would take a session from anyone.
  const auto open = dec({"--in-band", "--listen", "0.0.0.0:0", "--render", "none"});
  EXPECT_EQ(open.exit_code, 10) << open.err;
  EXPECT_EQ(enc({"--send-to", "127.0.0.1"}).exit_code, 2);
  EXPECT_EQ(enc({"--send-to", "127.0.0.1:0"}).exit_code, 2);
  EXPECT_EQ(enc({"--send-to", "[::1]:5000"}).exit_code, 2);  // the socket is --control's IPv4
  EXPECT_EQ(enc({"--describe-every", "-2"}).exit_code, 2);
  EXPECT_EQ(enc({"--carousel-kbps", "-1"}).exit_code, 2);
  const auto keyless = enc({"--send-to", "192.0.2.1:5000"});
  EXPECT_EQ(keyless.exit_code, 10) << keyless.err;
  EXPECT_EQ(enc({"--send-to", "192.0.2.1:5000", "--key", key, "--describe-every", "0"}).exit_code, 0);
}

}  // namespace
