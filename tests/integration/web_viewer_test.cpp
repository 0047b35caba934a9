// The browser viewer's decoder (decoder/web/web_viewer.hpp), natively: the same code the page
// runs as WebAssembly, fed the real encoder's stream (--send-to) off a UDP socket. Its head is
// the exported one (mbasic-web-head's files in the data folder), the same HeadModel as the
// desktop decoder's; every frame it decodes is exact (state hashes against the encoder's); the
// carousel's neutral frame gives it the texture; forged datagrams and a wrong key change
// nothing. The receive's own rules (reorder, loss, late, gaps) are the core's
// (tests/decoder/stream_player_test.cpp).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "mbasic/common/data_dir.hpp"
#include "mbasic/common/head_model.hpp"
#include "process.hpp"
#include "stream_lines.hpp"
#include "web_head.hpp"
#include "web_viewer.hpp"

namespace {

using mbasic::decoder::web::WebViewer;
using mbasic::testing::Process;
using mbasic::testing::ProcessOutcome;
const std::string kBin = MBASIC_BIN_DIR;

std::string web_file(const std::string& name) { return mbasic::testing::slurp_file(mbasic::data_dir() / "web" / name); }

std::unique_ptr<WebViewer> make_viewer() {
  auto v = WebViewer::create(web_file("head.obj"), web_file("head.annotation.json"));
  EXPECT_TRUE(v.ok()) << (v.ok() ? "" : v.error().message);
  return v.ok() ? std::move(*v) : nullptr;
}

TEST(WebHead, TheExportedHeadIsTheDesktopDecodersHead) {
  auto desktop = mbasic::load_default_head_model();
  ASSERT_TRUE(desktop.ok()) << desktop.error().message;
  auto web = mbasic::decoder::web::load_web_head(web_file("head.obj"), web_file("head.annotation.json"));
  ASSERT_TRUE(web.ok()) << web.error().message;
  EXPECT_EQ(web->positions, desktop->positions);
  EXPECT_EQ(web->triangles, desktop->triangles);
  EXPECT_EQ(web->part, desktop->part);
  EXPECT_EQ(web->jaw_weight, desktop->jaw_weight);
  EXPECT_EQ(web->lid_angle, desktop->lid_angle);
}

TEST(WebHead, BadFilesAreRefused) {
  EXPECT_FALSE(mbasic::decoder::web::load_web_head("v 0 0 nope\n", web_file("head.annotation.json")).ok());
  EXPECT_FALSE(mbasic::decoder::web::load_web_head(web_file("head.obj"), "{not json").ok());
  EXPECT_FALSE(mbasic::decoder::web::load_web_head(web_file("head.obj"), "{\"format\": 1}").ok());
  EXPECT_FALSE(WebViewer::create("", web_file("head.annotation.json")).ok());
}

// The encoder's state hash after each frame it sent, by timestamp.
std::map<std::uint32_t, std::uint64_t> sent_hashes(const std::string& truth) {
  std::map<std::uint32_t, std::uint64_t> sent;
  for (const auto& l : mbasic::testing::json_lines(truth))
    if (l.contains("state_hash") && l.contains("ts90k"))
      sent[l["ts90k"].get<std::uint32_t>()] = l["state_hash"].get<std::uint64_t>();
  return sent;
}

// Whether the viewer's last frame is the encoder's, state hash for state hash.
bool last_frame_exact(const WebViewer& v, const std::map<std::uint32_t, std::uint64_t>& sent) {
  const auto line = nlohmann::json::parse(v.last_frame_json());
  const auto it = sent.find(line["ts90k"].get<std::uint32_t>());
  return it != sent.end() && it->second == line["state_hash"].get<std::uint64_t>();
}

// How many of the frames the viewer's last call decoded are the encoder's, hash for hash.
int frames_exact(const WebViewer& v, const std::map<std::uint32_t, std::uint64_t>& sent) {
  int exact = 0;
  for (const auto& text : v.frame_lines()) {
    const auto line = nlohmann::json::parse(text);
    const auto it = sent.find(line["ts90k"].get<std::uint32_t>());
    exact += it != sent.end() && it->second == line["state_hash"].get<std::uint64_t>();
  }
  return exact;
}

constexpr std::int64_t kFrameUs = 33333;  // datagrams arriving at 30 a second

struct Received {
  std::vector<std::vector<std::uint8_t>> datagrams;
};

// The encoder's stream to a socket of ours, until it exits.
Received receive_stream(const std::vector<std::string>& encoder_args, ProcessOutcome& outcome) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t n = sizeof a;
  EXPECT_EQ(::bind(fd, reinterpret_cast<const sockaddr*>(&a), sizeof a), 0);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &n);
  const int big = 4 << 20;
  ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
  std::vector<std::string> args = encoder_args;
  args.insert(args.end(), {"--send-to", "127.0.0.1:" + std::to_string(ntohs(a.sin_port))});
  Process enc(kBin + "/mbasic-encoder", args);
  Received r;
  std::vector<std::uint8_t> buf(2048);
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 200) > 0) {
      const auto got = ::recv(fd, buf.data(), buf.size(), 0);
      if (got > 0) r.datagrams.emplace_back(buf.begin(), buf.begin() + got);
      continue;
    }
    if (enc.poll()) break;
  }
  outcome = enc.wait();
  ::close(fd);
  return r;
}

TEST(WebViewer, DecodesTheEncodersStreamExactlyAndTakesTheNeutralFrame) {
  const std::string key = mbasic::testing::write_key_file("web_viewer", '4');
  const std::string truth = (mbasic::testing::scratch_dir() / "web_viewer_enc.jsonl").string();
  ProcessOutcome e;
  const Received r =
      receive_stream({"--source", "synthetic:talk", "--frames", "90", "--control", "127.0.0.1:0", "--key", key,
                      "--stats-interval", "0", "--carousel-kbps", "400", "--truth-out", truth},
                     e);
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const auto sent = sent_hashes(truth);

  auto v = make_viewer();
  ASSERT_TRUE(v);
  v->set_key(mbasic::protocol::parse_key_file_text(std::string(64, '4')).value());
  int decoded = 0, exact = 0;
  std::int64_t t = 0;
  for (const auto& d : r.datagrams) {
    const auto outcome = v->on_datagram(d, t += kFrameUs);
    const int n = static_cast<int>(v->frame_lines().size());
    EXPECT_TRUE(outcome != WebViewer::Outcome::decoded || n > 0);
    EXPECT_TRUE(n == 0 || outcome == WebViewer::Outcome::decoded || outcome == WebViewer::Outcome::neutral_frame);
    if (n == 0) continue;
    if (decoded == 0) {
      EXPECT_TRUE(nlohmann::json::parse(v->frame_lines().front())["key"].get<bool>());
    }
    decoded += n;
    exact += frames_exact(*v, sent);
    EXPECT_TRUE(last_frame_exact(*v, sent));
  }
  EXPECT_EQ(decoded, 90);
  EXPECT_EQ(exact, 90);
  EXPECT_EQ(v->counters().sessions, 1u);
  EXPECT_EQ(v->counters().rejected, 0u);
  EXPECT_EQ(v->counters().gaps, 0u);
  // The deformed head moved off the neutral one, and its view is the camera's or framed.
  EXPECT_NE(v->positions(), v->head().positions);
  ASSERT_TRUE(v->camera());
  EXPECT_TRUE(validate(v->view_pose(true, -1)).ok());

  // The neutral frame came whole from the carousel: the page decodes it, the viewer maps it.
  ASSERT_FALSE(v->neutral_jpeg().empty()) << v->summary_json();
  const cv::Mat bgr = cv::imdecode(v->neutral_jpeg(), cv::IMREAD_COLOR);
  ASSERT_FALSE(bgr.empty());
  cv::Mat rgba;
  cv::cvtColor(bgr, rgba, cv::COLOR_BGR2RGBA);
  EXPECT_FALSE(
      v->set_neutral_pixels(std::span<const std::uint8_t>(rgba.data, 16), rgba.cols, rgba.rows).ok());  // wrong size
  ASSERT_TRUE(
      v->set_neutral_pixels(std::span<const std::uint8_t>(rgba.data, rgba.total() * 4), rgba.cols, rgba.rows).ok());
  ASSERT_TRUE(v->texture());
  std::size_t seen = 0;
  for (const auto& uv : v->texture()->uv_seen) seen += uv.z > 0.5f;
  EXPECT_GT(seen, v->head().skin_vertices / 10);

  // Forgeries of the session's SSRC (a flipped byte in each real datagram) and a replay:
  // dropped (their sequence numbers are taken: replays, refused before any tag is checked),
  // and the state stays (the last frame's line is the same).
  const std::string before = v->last_frame_json();
  const auto decoded_before = v->counters().decoded;
  for (std::size_t i = r.datagrams.size() - 10; i < r.datagrams.size(); ++i) {
    auto forged = r.datagrams[i];
    forged[forged.size() / 2] ^= 0x10;
    EXPECT_EQ(v->on_datagram(forged, t += kFrameUs), WebViewer::Outcome::dropped);
    EXPECT_EQ(v->on_datagram(r.datagrams[i], t += kFrameUs), WebViewer::Outcome::dropped);  // replayed
  }
  EXPECT_EQ(v->last_frame_json(), before);
  EXPECT_EQ(v->counters().decoded, decoded_before);
  EXPECT_EQ(v->counters().replayed, 20u);

  // The wrong key: every description refused, nothing decoded.
  auto blind = make_viewer();
  ASSERT_TRUE(blind);
  blind->set_key(mbasic::protocol::parse_key_file_text(std::string(64, '9')).value());
  for (const auto& d : r.datagrams) EXPECT_NE(blind->on_datagram(d, t += kFrameUs), WebViewer::Outcome::decoded);
  EXPECT_EQ(blind->counters().decoded, 0u);
  EXPECT_EQ(blind->counters().sessions, 0u);
  EXPECT_GT(blind->counters().rejected, 0u);
}

}  // namespace
