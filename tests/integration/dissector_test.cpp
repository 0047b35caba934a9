// The Wireshark dissector against a real capture: tshark captures the stream on lo while
// this test sends it over UDP, then tshark decodes the capture with protocol/wireshark/
// mbasic.lua. Every packet must decode, none may be malformed, and every key frame's
// coordinates must equal what the decoder reconstructs. Needs tshark and capture rights.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <boost/asio/io_context.hpp>

#include "face_tracks.hpp"
#include "live_capture.hpp"
#include "mbasic/protocol/frame_codec.hpp"
#include "mbasic/protocol/secure.hpp"
#include "mbasic/transport/media_socket.hpp"

namespace mbasic {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;

std::string read_file(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string run(const std::string& cmd) {
  std::string out;
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return out;
  char buf[4096];
  while (std::size_t n = fread(buf, 1, sizeof buf, pipe)) out.append(buf, n);
  pclose(pipe);
  return out;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : s) {
    if (c == sep) {
      out.push_back(cur);
      cur.clear();
    } else cur.push_back(c);
  }
  out.push_back(cur);
  return out;
}

// Wireshark's expert severities (epan/proto.h): chat 0x00200000, note 0x00400000,
// warning 0x00600000, error 0x00800000; a field lists several with commas.
constexpr long kExpertWarning = 0x00600000;
long max_severity(const std::string& field) {
  long worst = 0;
  for (const auto& item : split(field, ','))
    if (!item.empty()) worst = std::max(worst, std::stol(item));
  return worst;
}

// Each profile (profile 1 carries the lip contour: its mask in two fields, its coordinates
// named) and each bitstream version: version 1's key frames show every coordinate, version
// 2's (arithmetic coded against a template) their fields only.
class Dissector : public ::testing::TestWithParam<std::tuple<PointProfile, unsigned>> {};

TEST_P(Dissector, DecodesEveryPacketOfARealCapture) {
  const auto [profile, version] = GetParam();
  const fs::path dir =
      fs::temp_directory_path() / ("mbasic_dissector_" + std::to_string(getpid()) + "_" +
                                   std::to_string(static_cast<int>(profile)) + "_v" + std::to_string(version));
  fs::create_directories(dir);
  const fs::path capture = dir / "stream.pcapng";

  // A free UDP port for the stream.
  boost::asio::io_context io;
  auto probe = transport::MediaReceiver::open(io, transport::parse_endpoint("127.0.0.1:0", true).value());
  ASSERT_TRUE(probe.ok());
  const std::uint16_t port = (*probe)->local_endpoint().port;

  testing::LiveCapture tshark("lo", "udp port " + std::to_string(port), capture.string());
  ASSERT_TRUE(tshark.wait_until_live()) << "tshark did not start capturing: " << tshark.log();

  // Send 3 s of the stream in clear (the dissector reads payloads, not ciphertext).
  auto sender = transport::MediaSender::open(io, (*probe)->local_endpoint()).value();
  sender.add_destination((*probe)->local_endpoint());
  protocol::CodecSettings settings;
  settings.profile = profile;
  settings.version = version;
  auto encoder = protocol::FrameEncoder::create(settings).value();
  protocol::FrameDecoder decoder({}, profile);
  protocol::PacketSealer sealer(std::nullopt, 0x5EED, 1000);
  testing::TrackSettings ts;
  ts.seconds = 3.0;
  std::map<int, std::pair<std::string, protocol::Frame>> sent;  // by send order
  int index = 0;
  for (const auto& f : testing::make_face_tracks(ts)) {
    FeaturePointSet points = f.points;
    testing::add_extensions(points, profile, f.timestamp_90k / 90000.0);
    auto e = encoder.encode(protocol::Frame{points, f.timestamp_90k}).value();
    auto d = decoder.decode(e.bytes).value();
    sent[index++] = {e.type == protocol::FrameType::key ? "0" : "1", d};
    ASSERT_TRUE(sender.send(sealer.seal(e.bytes, f.timestamp_90k, e.type == protocol::FrameType::key).value()).ok());
    std::this_thread::sleep_for(1ms);
  }
  // One bad payload (version 3) after the stream: the dissector must flag it, not pass it.
  const std::uint8_t bad_payload[] = {0xC2, 0x00, 0x00};
  protocol::PacketSealer bad_sealer(std::nullopt, 0x5EED, 2000);
  ASSERT_TRUE(sender.send(bad_sealer.seal(bad_payload, 0, false).value()).ok());
  ASSERT_TRUE(tshark.sync()) << tshark.log();
  tshark.stop();
  ASSERT_TRUE(fs::exists(capture)) << tshark.log();

  const std::string lua = std::string(MBASIC_SOURCE_DIR) + "/protocol/wireshark/mbasic.lua";
  const std::string fields =
      run("tshark -r " + capture.string() + " -X lua_script:" + lua + " -d udp.port==" + std::to_string(port) +
          ",rtp -Y udp.dstport==" + std::to_string(port) + " -T fields -E separator='|' -e rtp.seq" +
          " -e mbasic.frame_type -e mbasic.frame_number -e mbasic.valid_mask -e mbasic.coords" +
          " -e _ws.malformed -e _ws.expert.severity -e mbasic.contour_mask -e mbasic.iris_mask 2>" +
          (dir / "decode.log").string());
  const std::string decode_log = read_file(dir / "decode.log");
  EXPECT_EQ(decode_log.find("Lua"), std::string::npos) << "the dissector failed to load or run: " << decode_log;
  std::vector<std::string> lines;
  for (const auto& l : split(fields, '\n'))
    if (!l.empty()) lines.push_back(l);
  ASSERT_EQ(lines.size(), sent.size() + 1) << fields.substr(0, 2000);
  std::size_t keys = 0;
  for (const auto& line : lines) {
    const auto col = split(line, '|');
    ASSERT_EQ(col.size(), 9u) << line;
    const int seq = std::stoi(col[0]);
    if (seq == 2000) {
      EXPECT_GE(max_severity(col[6]), kExpertWarning) << "the bad payload was not flagged: " << line;
      continue;
    }
    const auto& [type, frame] = sent.at(seq - 1000);
    EXPECT_EQ(col[1], type) << line;
    // Malformed, or an expert item of warning or error severity (chat and note items, such
    // as the RTP dissector's stream notes, are information).
    EXPECT_TRUE(col[5].empty()) << "malformed: " << line;
    EXPECT_LT(max_severity(col[6]), kExpertWarning) << "expert warning or error: " << line;
    if (type != "0") continue;
    ++keys;
    EXPECT_EQ(std::stoul(col[3], nullptr, 16), frame.points.valid_mask & ((1u << 23) - 1));
    if (has_lip_contour(profile)) {
      ASSERT_FALSE(col[7].empty()) << line;
      EXPECT_EQ(std::stoul(col[7], nullptr, 16), (frame.points.valid_mask >> 23) & 0xFFFFu);
    } else {
      EXPECT_TRUE(col[7].empty()) << line;
    }
    if (has_eyes(profile)) {
      ASSERT_FALSE(col[8].empty()) << line;
      EXPECT_EQ(std::stoul(col[8], nullptr, 16), frame.points.valid_mask >> kShapePointCount);
      EXPECT_TRUE(frame.points.irises_complete()) << line;
    } else {
      EXPECT_TRUE(col[8].empty()) << line;
    }
    if (version == 2) {
      EXPECT_TRUE(col[4].empty()) << line;
      continue;
    }
    // Every coordinate as the decoder has it.
    std::size_t points = 0;
    for (const auto& item : split(col[4], ';')) {
      const auto colon = item.find(':');
      const auto id = feature_point_from_name(item.substr(0, colon));
      ASSERT_TRUE(id.has_value()) << item;
      const auto xy = split(item.substr(colon + 1), ',');
      EXPECT_NEAR(std::stod(xy[0]), frame.points.at(*id).x, 1e-6) << item;
      EXPECT_NEAR(std::stod(xy[1]), frame.points.at(*id).y, 1e-6) << item;
      ++points;
    }
    EXPECT_EQ(points, frame.points.valid_count());
  }
  EXPECT_EQ(keys, 3u);
  fs::remove_all(dir);
}
INSTANTIATE_TEST_SUITE_P(ProfilesAndVersions, Dissector,
                         ::testing::Combine(::testing::Values(PointProfile::paper, PointProfile::lip_contour,
                                                              PointProfile::eyes, PointProfile::lip_contour_eyes),
                                            ::testing::Values(1u, 2u)));

}  // namespace
}  // namespace mbasic
