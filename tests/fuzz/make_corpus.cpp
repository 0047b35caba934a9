// Writes the seed corpus of the fuzz targets (real payloads and packet sequences) into the
// directories given: make_corpus PAYLOAD_DIR STREAM_DIR CONTROL_DIR [DESCRIPTION_DIR]. The seeds are committed under
// tests/fuzz/corpus/; rerun this after a bitstream change.
#include <cstdio>
#include <fstream>
#include <string>

#include "face_tracks.hpp"
#include "mbasic/protocol/control.hpp"
#include "mbasic/protocol/description.hpp"
#include "mbasic/protocol/frame_codec.hpp"
#include "mbasic/protocol/secure.hpp"

int main(int argc, char** argv) {
  using namespace mbasic;
  if (argc != 4 && argc != 5) {
    std::fprintf(stderr, "usage: make_corpus PAYLOAD_DIR STREAM_DIR CONTROL_DIR [DESCRIPTION_DIR]\n");
    return 2;
  }
  testing::TrackSettings s;
  s.seconds = 1.2;
  auto track = testing::make_face_tracks(s);
  auto enc = protocol::FrameEncoder::create({}).value();
  std::string stream;
  for (std::size_t i = 0; i < track.size(); ++i) {
    auto e = enc.encode(protocol::Frame{track[i].points, track[i].timestamp_90k}).value();
    if (i < 6 || i == 30) {
      std::ofstream(std::string(argv[1]) + "/frame_" + std::to_string(i), std::ios::binary)
          .write(reinterpret_cast<const char*>(e.bytes.data()), static_cast<std::streamsize>(e.bytes.size()));
    }
    if (i < 12 && e.bytes.size() < 256) {
      const std::uint16_t seq = static_cast<std::uint16_t>(100 + i);
      const std::uint32_t ts = track[i].timestamp_90k;
      const unsigned char rec[8] = {
          static_cast<unsigned char>(e.bytes.size()), static_cast<unsigned char>(i % 3 ? 2 : 6),
          static_cast<unsigned char>(seq >> 8),       static_cast<unsigned char>(seq),
          static_cast<unsigned char>(ts >> 24),       static_cast<unsigned char>(ts >> 16),
          static_cast<unsigned char>(ts >> 8),        static_cast<unsigned char>(ts)};
      stream.append(reinterpret_cast<const char*>(rec), 8);
      stream.append(reinterpret_cast<const char*>(e.bytes.data()), e.bytes.size());
    }
  }
  std::ofstream(std::string(argv[2]) + "/stream_0", std::ios::binary) << stream;
  // Joined payloads (--frames-per-packet): three frames back to back.
  {
    auto enc_joined = protocol::FrameEncoder::create({}).value();
    std::vector<protocol::EncodedFrame> group;
    for (std::size_t i = 0; i < 6; ++i) {
      group.push_back(enc_joined.encode(protocol::Frame{track[i].points, track[i].timestamp_90k}).value());
      if (group.size() < 3) continue;
      const auto joined = protocol::join_frames(group).value();
      std::ofstream(std::string(argv[1]) + "/joined_" + std::to_string(i), std::ios::binary)
          .write(reinterpret_cast<const char*>(joined.data()), static_cast<std::streamsize>(joined.size()));
      group.clear();
    }
  }
  // Version 1's payloads (old recordings stay decodable).
  protocol::CodecSettings old;
  old.version = 1;
  auto enc_v1 = protocol::FrameEncoder::create(old).value();
  for (std::size_t i = 0; i < 4; ++i) {
    auto e = enc_v1.encode(protocol::Frame{track[i].points, track[i].timestamp_90k}).value();
    std::ofstream(std::string(argv[1]) + "/frame_v1_" + std::to_string(i), std::ios::binary)
        .write(reinterpret_cast<const char*>(e.bytes.data()), static_cast<std::streamsize>(e.bytes.size()));
  }
  // Profile 1's payloads: the same track with the lip contour.
  protocol::CodecSettings lips;
  lips.profile = protocol::Profile::lip_contour;
  auto enc1 = protocol::FrameEncoder::create(lips).value();
  for (std::size_t i = 0; i < 4; ++i) {
    FeaturePointSet points = track[i].points;
    testing::add_lip_contour(points);
    auto e = enc1.encode(protocol::Frame{points, track[i].timestamp_90k}).value();
    std::ofstream(std::string(argv[1]) + "/frame_profile1_" + std::to_string(i), std::ios::binary)
        .write(reinterpret_cast<const char*>(e.bytes.data()), static_cast<std::streamsize>(e.bytes.size()));
  }

  // The eyes' payloads: alone (profile 2) and with the lip contour (3).
  for (const auto profile : {protocol::Profile::eyes, protocol::Profile::lip_contour_eyes}) {
    protocol::CodecSettings eyes;
    eyes.profile = profile;
    auto enc_eyes = protocol::FrameEncoder::create(eyes).value();
    for (std::size_t i = 0; i < 4; ++i) {
      FeaturePointSet points = track[i].points;
      testing::add_extensions(points, profile, track[i].timestamp_90k / 90000.0);
      auto e = enc_eyes.encode(protocol::Frame{points, track[i].timestamp_90k}).value();
      std::ofstream(std::string(argv[1]) + "/frame_profile" + std::to_string(static_cast<unsigned>(profile)) + "_" +
                        std::to_string(i),
                    std::ios::binary)
          .write(reinterpret_cast<const char*>(e.bytes.data()), static_cast<std::streamsize>(e.bytes.size()));
    }
  }

  // One of each control message, after the chunk-size byte.
  using namespace mbasic::protocol;
  Hello profile1_hello;
  profile1_hello.profile = 1;
  SessionParams profile1_params;
  profile1_params.profile = PointProfile::lip_contour;
  std::vector<ControlMessage> all = {Hello{},         profile1_hello,    Auth{},           SessionParams{},
                                     profile1_params, KeyFrameRequest{}, ReceiverReport{}, Bye{}};
  Calibration c;
  c.fx = c.fy = 800;
  c.cx = 320;
  c.cy = 240;
  c.width = 640;
  c.height = 480;
  c.neutral.set(FeaturePointId::chin, {1, 2});
  all.push_back(c);
  c.neutral.set(lip_contour_id(5), {3, 4});
  all.push_back(c);
  c.neutral.set(FeaturePointId::iris_l, {5, 6});
  all.push_back(c);
  Hello eyes_hello;
  eyes_hello.profile = 3;
  SessionParams eyes_params;
  eyes_params.profile = PointProfile::eyes;
  all.push_back(eyes_hello);
  all.push_back(eyes_params);
  std::string control(1, char(7));
  for (const auto& m : all) {
    const auto b = serialize(m);
    control.append(reinterpret_cast<const char*>(b.data()), b.size());
  }
  std::ofstream(std::string(argv[3]) + "/session_0", std::ios::binary) << control;

  // The description fuzzer's seeds: a description's bytes, and its datagram unkeyed and
  // sealed with the fuzzer's key (all zeros), each after the byte that picks the mode.
  if (argc == 5) {
    StreamDescription d;
    d.params.ssrc = 0x01020304;
    d.calibration = c;
    const auto bytes = serialize_description(d);
    const auto fragments = fragment_description(bytes, DescriptionKind::session, 1).value();
    const auto write = [&](const std::string& name, char mode, std::span<const std::uint8_t> b) {
      std::ofstream f(std::string(argv[4]) + "/" + name, std::ios::binary);
      f << mode;
      f.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
    };
    write("description", 0, bytes);
    SessionNonce nonce{};
    nonce[0] = 9;
    PacketSealer clear(std::nullopt, d.params.ssrc, 70000);
    write("datagram_clear", 1, clear.seal_description(fragments[0], 1234, nonce).value());
    PacketSealer sealed(derive_media_key(Key{}, nonce, d.params.ssrc), d.params.ssrc, 70000);
    write("datagram_sealed", 2, sealed.seal_description(fragments[0], 1234, nonce).value());
  }
  return 0;
}
