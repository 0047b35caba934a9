// Both viewers on recorded streams, against what they gave at 6053835 (before their receive
// paths became one, decoder/stream_player.hpp; rewritten for a head that moves them, see
// tests/data/stream/README.md): the desktop decoder replaying the capture
// (--replay) and the browser viewer's decoder fed its datagrams at their capture times must
// give exactly the frames, state hashes, poses and parameters in tests/data/stream/.
//
// The captures: the encoder's synthetic camera (synthetic:talk, 90 frames, --key of 64 '7's)
// sent in band (--send-to) to `mbasic-decoder --in-band --record`; talk_joined with
// --frames-per-packet 3 (a datagram of three frames: the desktop paces them, the page plays
// them at once). MBASIC_WRITE_GOLDEN=1 writes the expected files instead of comparing.
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "mbasic/common/data_dir.hpp"
#include "mbasic/transport/capture.hpp"
#include "process.hpp"
#include "stream_lines.hpp"
#include "web_viewer.hpp"

namespace {

namespace fs = std::filesystem;
using mbasic::decoder::web::WebViewer;
const std::string kBin = MBASIC_BIN_DIR;
const fs::path kData = fs::path(MBASIC_TEST_DATA) / "stream";

bool writing() { return std::getenv("MBASIC_WRITE_GOLDEN") != nullptr; }

// What a frame line holds that does not depend on the clock.
nlohmann::json frame_of(const nlohmann::json& line) {
  return {{"ts90k", line["ts90k"]},     {"state_hash", line["state_hash"]}, {"key", line["key"]},
          {"yaw", line["pose"]["yaw"]}, {"pitch", line["pose"]["pitch"]},   {"roll", line["pose"]["roll"]},
          {"params", line["params"]}};
}

void compare_or_write(const std::vector<nlohmann::json>& got, const fs::path& expected_file) {
  if (writing()) {
    std::ofstream out(expected_file);
    for (const auto& f : got) out << f.dump() << "\n";
    return;
  }
  const auto expected = mbasic::testing::json_lines(expected_file.string());
  ASSERT_EQ(got.size(), expected.size()) << expected_file;
  for (std::size_t i = 0; i < got.size(); ++i) ASSERT_EQ(got[i], expected[i]) << expected_file << " frame " << i;
}

std::string key_file() { return mbasic::testing::write_key_file("golden", '7'); }

class StreamGolden : public ::testing::TestWithParam<std::string> {};

TEST_P(StreamGolden, TheDesktopDecodersReplayGivesTheRecordedFrames) {
  const std::string out = (mbasic::testing::scratch_dir() / ("golden_" + GetParam() + ".jsonl")).string();
  const auto r = mbasic::testing::run_process(
      kBin + "/mbasic-decoder", {"--replay", (kData / (GetParam() + ".pcapng")).string(), "--in-band", "--replay-fast",
                                 "--key", key_file(), "--render", "none", "--params-out", out, "--log-level", "warn"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::vector<nlohmann::json> frames;
  for (const auto& l : mbasic::testing::json_lines(out))
    if (l["kind"] == "params") frames.push_back(frame_of(l));
  EXPECT_EQ(frames.size(), 90u);
  compare_or_write(frames, kData / (GetParam() + ".desktop.jsonl"));
}

TEST_P(StreamGolden, TheBrowserViewersDecoderGivesTheRecordedFrames) {
  auto viewer = WebViewer::create(mbasic::testing::slurp_file(mbasic::data_dir() / "web" / "head.obj"),
                                  mbasic::testing::slurp_file(mbasic::data_dir() / "web" / "head.annotation.json"));
  ASSERT_TRUE(viewer) << viewer.error().message;
  auto key = mbasic::protocol::load_key_file(key_file());
  ASSERT_TRUE(key) << key.error().message;
  (*viewer)->set_key(*key);
  auto reader = mbasic::transport::CaptureReader::open((kData / (GetParam() + ".pcapng")).string());
  ASSERT_TRUE(reader) << reader.error().message;
  std::vector<nlohmann::json> frames;
  for (;;) {
    auto f = (*reader)->next();
    ASSERT_TRUE(f) << f.error().message;
    if (!*f) break;
    auto p = mbasic::transport::decode_captured_frame((*reader)->link_type(), (*f)->bytes);
    ASSERT_TRUE(p && *p);
    (void)(*viewer)->on_tick((*f)->time_us);
    for (const auto& l : (*viewer)->frame_lines()) frames.push_back(frame_of(nlohmann::json::parse(l)));
    (void)(*viewer)->on_datagram((**p).payload, (*f)->time_us);
    for (const auto& l : (*viewer)->frame_lines()) frames.push_back(frame_of(nlohmann::json::parse(l)));
  }
  EXPECT_EQ(frames.size(), 90u);
  compare_or_write(frames, kData / (GetParam() + ".web.jsonl"));
}

INSTANTIATE_TEST_SUITE_P(Captures, StreamGolden, ::testing::Values("talk", "talk_joined"));

}  // namespace
