// Record and replay: an authenticated session between the two daemons, captured four ways
// at once (tshark on lo: Ethernet; tshark on any: Linux cooked v2 and v1; each daemon's --record),
// and every capture replayed with --replay: the same decoded parameters, frame by frame, as
// the live decoder. Then the damaged and the wrong captures. Needs tshark and capture rights
// (root, as in CI).
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <thread>

#include <gtest/gtest.h>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ip/udp.hpp>
#include <nlohmann/json.hpp>

#include "live_capture.hpp"
#include "mbasic/transport/capture.hpp"
#include "process.hpp"

namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using mbasic::testing::Process;
using mbasic::testing::run_process;

std::string bin(const std::string& name) { return std::string(MBASIC_BIN_DIR) + "/" + name; }

// Decoded frames by RTP timestamp: the state hash and the parameters.
std::map<std::uint32_t, nlohmann::json> decoded(const fs::path& params) {
  std::map<std::uint32_t, nlohmann::json> out;
  std::ifstream in(params);
  std::string line;
  while (std::getline(in, line)) {
    auto j = nlohmann::json::parse(line, nullptr, false);
    if (!j.is_discarded() && j.value("kind", "") == "params")
      out[j["ts90k"].get<std::uint32_t>()] = {j["state_hash"], j["params"]};
  }
  return out;
}

std::uint16_t free_port() { return mbasic::testing::free_tcp_port(); }

class Replay : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("mbasic_replay_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    {
      std::mt19937_64 rng(7);
      std::ofstream key(dir_ / "psk.key");
      for (int i = 0; i < 4; ++i) {
        char hex[17];
        std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(rng()));
        key << hex;
      }
    }
    fs::permissions(dir_ / "psk.key", fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
    const std::string control = std::to_string(free_port()), media = std::to_string(free_port());
    const std::string filter = "tcp port " + control + " or udp port " + media;
    mbasic::testing::LiveCapture lo("lo", filter, (dir_ / "lo.pcapng").string());
    mbasic::testing::LiveCapture any("any", filter, (dir_ / "any.pcapng").string(), "LINUX_SLL2");
    mbasic::testing::LiveCapture any_v1("any", filter, (dir_ / "any_v1.pcapng").string(), "LINUX_SLL");
    ASSERT_TRUE(lo.wait_until_live()) << lo.log();
    ASSERT_TRUE(any.wait_until_live()) << any.log();
    ASSERT_TRUE(any_v1.wait_until_live()) << any_v1.log();
    const std::string key = (dir_ / "psk.key").string();
    // A stream in its third sequence cycle that wraps mid-recording: no capture can be opened
    // from its 16-bit numbers alone; each replay places it by the position it recorded
    // (the recordings' description, the captured control channel's StreamPosition).
    Process enc(bin("mbasic-encoder"),
                {"--source", "synthetic:talk", "--frames", "75", "--control", "127.0.0.1:" + control, "--key", key,
                 "--wait-decoders", "1", "--stats-interval", "0", "--first-sequence", std::to_string(3 * 65536 - 40),
                 "--record", (dir_ / "encoder.pcapng").string()});
    EXPECT_TRUE(enc.wait_for_err("control on ", 60s)) << enc.err_so_far();
    const auto dec = run_process(bin("mbasic-decoder"),
                                 {"--connect", "127.0.0.1:" + control, "--key", key, "--listen", "127.0.0.1:" + media,
                                  "--render", "none", "--params-out", (dir_ / "live.jsonl").string(), "--record",
                                  (dir_ / "decoder.pcapng").string(), "--stats-interval", "0"});
    live_exit_ = dec.exit_code;
    live_err_ = dec.err;
    enc.wait();
    EXPECT_TRUE(lo.sync()) << lo.log();
    EXPECT_TRUE(any.sync()) << any.log();
    EXPECT_TRUE(any_v1.sync()) << any_v1.log();
    lo.stop();
    any.stop();
    any_v1.stop();
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }

  static void expect_same_as_live(const std::string& capture) {
    ASSERT_EQ(live_exit_, 0) << live_err_;
    const auto live = decoded(dir_ / "live.jsonl");
    ASSERT_GE(live.size(), 70u);
    const fs::path out = dir_ / (capture + ".jsonl");
    const auto r =
        run_process(bin("mbasic-decoder"), {"--replay", (dir_ / capture).string(), "--key", (dir_ / "psk.key").string(),
                                            "--replay-fast", "--render", "none", "--params-out", out.string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    const auto replayed = decoded(out);
    EXPECT_EQ(replayed.size(), live.size()) << capture;
    std::size_t equal = 0;
    for (const auto& [ts, v] : live) {
      auto it = replayed.find(ts);
      if (it != replayed.end() && it->second == v) ++equal;
    }
    EXPECT_EQ(equal, live.size()) << capture;
  }

  static inline fs::path dir_;
  static inline int live_exit_ = -1;
  static inline std::string live_err_;
};

// The captures are what their names say: Ethernet on lo (link type 1), Linux cooked v2 (276)
// and v1 (113) on any, so each replay test exercises its own link layer.
int link_type_of(const fs::path& capture) {
  auto reader = mbasic::transport::CaptureReader::open(capture.string());
  EXPECT_TRUE(reader.ok()) << capture;
  return reader.ok() ? (*reader)->link_type() : -1;
}

// The neutral irises travel with the calibration only in a stream with the eyes: without them a
// decoder from before the eyes (its calibration mask ends at the lip contour) takes the session.
// The recording's session description holds the calibration's neutral points as sent.
TEST(ReplayRecording, TheNeutralIrisesGoWithTheEyesOnly) {
  const fs::path dir = fs::temp_directory_path() / ("mbasic_irises_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (const char* eyes : {"off", "on"}) {
    const fs::path rec = dir / (std::string(eyes) + ".pcapng");
    const auto r =
        run_process(bin("mbasic-encoder"), {"--source", "synthetic:talk", "--extractor", "truth", "--eyes", eyes,
                                            "--frames", "12", "--no-pace", "--stats-interval", "0", "--send-to",
                                            "127.0.0.1:" + std::to_string(free_port()), "--record", rec.string()});
    ASSERT_EQ(r.exit_code, 0) << r.err;
    auto reader = mbasic::transport::CaptureReader::open(rec.string());
    ASSERT_TRUE(reader.ok()) << reader.error().message;
    auto session = mbasic::transport::parse_session_description((*reader)->comment());
    ASSERT_TRUE(session.ok()) << (*reader)->comment();
    EXPECT_TRUE(session->camera.neutral.core_complete()) << eyes;
    EXPECT_EQ(session->camera.neutral.irises_complete(), std::string(eyes) == "on") << (*reader)->comment();
    EXPECT_EQ(session->profile, std::string(eyes) == "on" ? mbasic::PointProfile::eyes : mbasic::PointProfile::paper);
  }
  fs::remove_all(dir);
}

TEST_F(Replay, TsharkOnLoopbackGivesTheLiveParameters) {
  EXPECT_EQ(link_type_of(dir_ / "lo.pcapng"), 1);
  expect_same_as_live("lo.pcapng");
}
TEST_F(Replay, TsharkOnAnyLinuxCookedGivesTheLiveParameters) {
  EXPECT_EQ(link_type_of(dir_ / "any.pcapng"), 276);
  expect_same_as_live("any.pcapng");
}
TEST_F(Replay, TsharkOnAnyLinuxCookedV1GivesTheLiveParameters) {
  EXPECT_EQ(link_type_of(dir_ / "any_v1.pcapng"), 113);
  expect_same_as_live("any_v1.pcapng");
}
TEST_F(Replay, DecoderRecordingGivesTheLiveParameters) { expect_same_as_live("decoder.pcapng"); }
TEST_F(Replay, EncoderRecordingGivesTheLiveParameters) { expect_same_as_live("encoder.pcapng"); }

TEST_F(Replay, TruncatedCaptureDecodesWhatIsThereThenFails) {
  const fs::path cut = dir_ / "cut.pcapng";
  {
    std::ifstream in(dir_ / "lo.pcapng", std::ios::binary);
    std::string all((std::istreambuf_iterator<char>(in)), {});
    // Cut inside the media: the control channel (with the calibration's JPEG) comes first,
    // the last twenty-odd datagrams (about 120 bytes each with their headers) go.
    ASSERT_GT(all.size(), 8000u);
    std::ofstream(cut, std::ios::binary) << all.substr(0, all.size() - 2501);
  }
  const auto r = run_process(bin("mbasic-decoder"),
                             {"--replay", cut.string(), "--key", (dir_ / "psk.key").string(), "--replay-fast",
                              "--render", "none", "--params-out", (dir_ / "cut.jsonl").string()});
  EXPECT_EQ(r.exit_code, 12) << r.err;
  EXPECT_NE(r.err.find("damaged"), std::string::npos) << r.err;
  const auto part = decoded(dir_ / "cut.jsonl");
  EXPECT_GT(part.size(), 10u);
  EXPECT_LT(part.size(), decoded(dir_ / "live.jsonl").size());
}

TEST_F(Replay, SealedWithoutKeyWrongKeyJunkAndMissing) {
  auto r = run_process(bin("mbasic-decoder"),
                       {"--replay", (dir_ / "encoder.pcapng").string(), "--replay-fast", "--render", "none"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  EXPECT_NE(r.err.find("--key"), std::string::npos) << r.err;
  // The wrong key: every datagram fails its tag, nothing is decoded.
  const fs::path wrong = dir_ / "wrong.key";
  std::ofstream(wrong) << std::string(64, 'a');
  fs::permissions(wrong, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
  r = run_process(bin("mbasic-decoder"),
                  {"--replay", (dir_ / "encoder.pcapng").string(), "--key", wrong.string(), "--replay-fast", "--render",
                   "none", "--params-out", (dir_ / "wrong.jsonl").string()});
  EXPECT_EQ(decoded(dir_ / "wrong.jsonl").size(), 0u);
  EXPECT_NE(r.err.find("\"rejected\":75"), std::string::npos) << r.err;
  std::ofstream(dir_ / "junk.pcap") << "not a capture at all";
  r = run_process(bin("mbasic-decoder"), {"--replay", (dir_ / "junk.pcap").string(), "--render", "none"});
  EXPECT_EQ(r.exit_code, 12) << r.err;
  r = run_process(bin("mbasic-decoder"), {"--replay", (dir_ / "none.pcapng").string(), "--render", "none"});
  EXPECT_EQ(r.exit_code, 12) << r.err;
}

}  // namespace
