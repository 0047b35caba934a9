// The two daemons as processes: mbasic-loopback's runs (clean, lossy, an outage, duplicates
// and reordering), and each daemon's clear refusals (wrong key, port in use, no key for a
// non-loopback address, a missing key file). Figures against targets live in
// docs/benchmarks.md; these tests assert what must hold on any machine.
//
// One file for the daemons' end-to-end tests: they share the process helpers and the runs'
// agreement checks; the in-band, replay, Janus and web viewer tests are files of their own.
#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/write.hpp>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "free_port.hpp"
#include "mbasic/protocol/control.hpp"
#include "mbasic/transport/address.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"
#include "process.hpp"

namespace {

namespace fs = std::filesystem;

using Outcome = mbasic::testing::ProcessOutcome;

Outcome run(const std::string& bin, const std::vector<std::string>& args) {
  return mbasic::testing::run_process(std::string(MBASIC_BIN_DIR) + "/" + bin, args);
}

nlohmann::json loopback(std::vector<std::string> args) {
  args.push_back("--json");
  const Outcome r = run("mbasic-loopback", args);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  EXPECT_FALSE(j.is_discarded()) << r.out;
  return j;
}

TEST(Daemons, CleanLinkCarriesEveryFrameExactly) {
  const auto j = loopback({"--frames", "90", "--extractor", "truth"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["frames"]["captured"], 90);
  EXPECT_EQ(j["frames"]["sent"], 90);
  EXPECT_EQ(j["frames"]["decoded"], 90);
  EXPECT_GE(j["frames"]["rendered"].get<int>(), 85);
  EXPECT_EQ(j["packets"]["lost"], 0);
  EXPECT_EQ(j["packets"]["rejected"], 0);
  EXPECT_GT(j["key_frames_decoded"].get<int>(), 0);
  EXPECT_EQ(j["key_frames_state_equal"], j["key_frames_decoded"]);
  // With the true points, the synthesizer's pose and parameters follow the camera.
  EXPECT_LT(j["fp_err_px_mean"].get<double>(), 0.5);
  EXPECT_LT(j["rot_err_deg_median"].get<double>(), 1.5);
  EXPECT_LT(j["param_rmse"].get<double>(), 0.1);
  EXPECT_LT(j["payload_kbps"].get<double>(), 10.0);
  // The latency's two shares (encoder: capture to sent; the rest: sent to parameters ready)
  // are each within the whole, frame by frame, so their percentiles are too (no timing target).
  const auto& lat = j["latency_ms"];
  EXPECT_GE(lat["capture_to_sent_p50"].get<double>(), 0.0);
  EXPECT_GE(lat["sent_to_params_p50"].get<double>(), 0.0);
  EXPECT_LE(lat["capture_to_sent_p50"].get<double>(), lat["params_p50"].get<double>());
  EXPECT_LE(lat["sent_to_params_p50"].get<double>(), lat["params_p50"].get<double>());
  EXPECT_LE(lat["capture_to_sent_p99"].get<double>(), lat["params_p99"].get<double>());
  // ... and the decoder's share split at the datagram's arrival, and the draw within the render.
  EXPECT_GE(lat["sent_to_received_p50"].get<double>(), 0.0);
  EXPECT_LE(lat["sent_to_received_p50"].get<double>(), lat["sent_to_params_p50"].get<double>());
  EXPECT_LE(lat["received_to_params_p50"].get<double>(), lat["sent_to_params_p50"].get<double>());
  EXPECT_GE(lat["params_to_rendered_p50"].get<double>(), 0.0);
  EXPECT_LE(lat["params_to_rendered_p50"].get<double>(), lat["render_p50"].get<double>());
  // No impairment asked for: encoder to decoder directly, no proxy between them.
  EXPECT_EQ(j["packets"]["via_proxy"], false);
  EXPECT_EQ(j["packets"]["proxy_in"], 0);
}

// --frames-per-packet 3: a third of the datagrams (a key frame starts its own), every frame
// decoded exactly, played in order, and the wire rate about halved.
TEST(Daemons, FramesJoinedInDatagramsDecodeExactly) {
  const auto one = loopback({"--frames", "90", "--extractor", "truth", "--render", "none"});
  const auto three =
      loopback({"--frames", "90", "--extractor", "truth", "--render", "none", "--frames-per-packet", "3"});
  ASSERT_TRUE(one.is_object() && three.is_object());
  EXPECT_EQ(three["frames"]["sent"], 90);
  EXPECT_EQ(three["frames"]["decoded"], 90);
  EXPECT_EQ(three["frames_state_equal"], 90);
  EXPECT_EQ(one["frames"]["datagrams"], 90);
  EXPECT_LE(three["frames"]["datagrams"].get<int>(), 34);  // 30, and a key frame's flush each second
  EXPECT_GE(three["frames"]["datagrams"].get<int>(), 30);
  EXPECT_EQ(three["packets"]["lost"], 0);
  EXPECT_LT(three["wire_kbps"].get<double>(), 0.6 * one["wire_kbps"].get<double>());
  EXPECT_LT(three["rot_err_deg_median"].get<double>(), 1.5);
}

TEST(Daemons, BurstLossConcealsAndResyncsAtKeyFrames) {
  const auto j =
      loopback({"--frames", "150", "--extractor", "truth", "--loss", "0.2", "--burst-ms", "30", "--seed", "7"});
  EXPECT_EQ(j["packets"]["via_proxy"], true);
  ASSERT_TRUE(j.is_object());
  EXPECT_GT(j["packets"]["lost"].get<int>(), 10);
  EXPECT_GT(j["key_frames_decoded"].get<int>(), 1);
  EXPECT_EQ(j["key_frames_state_equal"], j["key_frames_decoded"]);
  // Every frame decoded is the encoder's: none against a reference lost in a burst.
  EXPECT_EQ(j["frames_state_equal"], j["frames"]["decoded"]);
  // A frame at (nearly) every tick: the held face while frames are missing.
  EXPECT_GE(j["frames"]["rendered"].get<int>(), 135);
}

TEST(Daemons, OutageRecoversWithinAKeyInterval) {
  const auto j = loopback({"--frames", "150", "--extractor", "truth", "--outage-at", "2", "--outage-ms", "1000"});
  ASSERT_TRUE(j.is_object());
  ASSERT_FALSE(j["recovery_ms"].is_null());
  EXPECT_LE(j["recovery_ms"].get<double>(), 1000.0);
  // The outage is timed from the stream's first datagram: a second of a 30 frames/s stream,
  // whatever the daemons' start-up took (it is seconds under ASan on a loaded machine), and
  // the decoder counts every datagram it took as lost.
  const int outage_dropped = j["packets"]["proxy_outage_dropped"].get<int>();
  EXPECT_GT(outage_dropped, 20);
  EXPECT_GE(j["packets"]["lost"].get<int>(), outage_dropped);
}

// A stream numbered from its third sequence cycle, with an outage across the next 16-bit
// wrap: the decoder places datagrams by the stream position the encoder tells over TCP (its
// first datagram cannot be opened otherwise: the AEAD nonce is the extended number), and
// recovers within a key interval after the outage.
TEST(Daemons, AStreamPastItsFirstCycleRecoversFromAnOutageAcrossAWrap) {
  const std::uint64_t first = 3 * 65536 - 45;  // the wrap falls inside the outage (datagrams ~30..60)
  const auto j = loopback({"--frames", "150", "--extractor", "truth", "--render", "none", "--outage-at", "1",
                           "--outage-ms", "1000", "--first-sequence", std::to_string(first)});
  ASSERT_TRUE(j.is_object());
  ASSERT_FALSE(j["recovery_ms"].is_null());
  EXPECT_LE(j["recovery_ms"].get<double>(), 1000.0);
  const int outage_dropped = j["packets"]["proxy_outage_dropped"].get<int>();
  EXPECT_GT(outage_dropped, 20);
  EXPECT_EQ(j["packets"]["rejected"].get<int>(), 0);
  EXPECT_GE(j["frames"]["decoded"].get<int>(), 150 - outage_dropped - 35);
  EXPECT_EQ(j["key_frames_state_equal"], j["key_frames_decoded"]);
}

// An outage longer than RFC 3550's dropout (3000 datagrams: 100 s at 30 frames/s, here
// compressed by a frame rate of 240): the decoder resumes within a key interval, its tag
// proving the jump (it rejected every datagram for good before).
TEST(Daemons, AnOutageLongerThanTheDropoutRecoversWithinAKeyInterval) {
  const auto j = loopback({"--frames", "4300", "--fps", "240", "--extractor", "truth", "--render", "none",
                           "--outage-at", "1", "--outage-datagrams", "3500"});
  ASSERT_TRUE(j.is_object());
  EXPECT_EQ(j["packets"]["proxy_outage_dropped"].get<int>(), 3500);
  ASSERT_FALSE(j["recovery_ms"].is_null());
  EXPECT_LE(j["recovery_ms"].get<double>(), 1000.0);
  EXPECT_EQ(j["packets"]["rejected"].get<int>(), 0);
  EXPECT_GE(j["frames"]["decoded"].get<int>(), 4300 - 3500 - 240);
}

TEST(Daemons, DuplicatesAndReorderingAreCountedNotDecodedTwice) {
  const auto j = loopback(
      {"--frames", "120", "--extractor", "truth", "--duplicate", "0.2", "--reorder", "0.1", "--jitter-ms", "5"});
  ASSERT_TRUE(j.is_object());
  EXPECT_GT(j["packets"]["duplicate"].get<int>(), 5);
  EXPECT_GT(j["packets"]["proxy_reordered"].get<int>(), 3);
  // The jitter buffer puts reordered packets back in order: (nearly) every frame decodes.
  EXPECT_LE(j["frames"]["decoded"].get<int>(), 120);
  EXPECT_GE(j["frames"]["decoded"].get<int>(), 114);
  EXPECT_EQ(j["key_frames_state_equal"], j["key_frames_decoded"]);
}

std::string write_key(const std::string& name, char digit) {
  const fs::path p = mbasic::testing::scratch_dir() / (name + ".key");
  std::ofstream(p) << std::string(64, digit) << "\n";
  fs::permissions(p, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
  return p.string();
}

using mbasic::testing::free_tcp_port;

// A camera's calibration frames are stale by the time a decoder is there: the encoder streams
// from the camera's next frame (a file or the synthetic camera streams them first). The
// camera is /dev/video0 emulated by the V4L2 shim.
TEST(Daemons, CameraStreamsFromItsNextFrameNotItsCalibrationFrames) {
  const std::string port = std::to_string(free_tcp_port());
  const fs::path truth = mbasic::testing::scratch_dir() / "camera_truth.jsonl";
  const char* asan = std::getenv("ASAN_OPTIONS");
  mbasic::testing::Process enc(
      std::string(MBASIC_BIN_DIR) + "/mbasic-encoder",
      {"--source", "v4l2:/dev/video0", "--pixel-format", "MJPG", "--calibration-frames", "5", "--frames", "20",
       "--control", "127.0.0.1:" + port, "--wait-decoders", "1", "--stats-interval", "0", "--truth-out",
       truth.string()},
      {std::string("LD_PRELOAD=") + MBASIC_V4L2_SHIM,
       "ASAN_OPTIONS=" + std::string(asan ? std::string(asan) + ":" : "") + "verify_asan_link_order=0",
       std::string("MBASIC_SHIM_IMAGE=") + MBASIC_TEST_DATA + "/camera/synthetic_talk_0.png"});
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  EXPECT_NE(enc.err_so_far().find("a camera: streaming from its next frame"), std::string::npos) << enc.err_so_far();
  const Outcome dec =
      run("mbasic-decoder", {"--connect", "127.0.0.1:" + port, "--render", "none", "--stats-interval", "0"});
  const Outcome e = enc.wait();
  EXPECT_EQ(e.exit_code, 0) << e.err;
  EXPECT_EQ(dec.exit_code, 0) << dec.err;
  std::vector<std::uint64_t> sent;
  std::ifstream in(truth);
  for (std::string line; std::getline(in, line);) {
    const auto j = nlohmann::json::parse(line);
    if (j.contains("index") && j.value("sent", false)) sent.push_back(j.at("index").get<std::uint64_t>());
  }
  ASSERT_EQ(sent.size(), 20u) << e.err;
  EXPECT_GE(sent.front(), 5u);  // past the five calibration frames
  for (std::size_t k = 1; k < sent.size(); ++k) EXPECT_EQ(sent[k], sent[k - 1] + 1);
  EXPECT_NE(dec.err.find("\"decoded\":20"), std::string::npos) << dec.err;
}

// Frames without a face: after a few searches that find none, the encoder searches one frame
// in five (--no-face-skip 4), and a face that appears is found within five frames and then
// on every frame. With --no-face-skip 0 every frame is searched.
TEST(Daemons, FramesWithoutAFaceAreSearchedLessOften) {
  const fs::path dir = mbasic::testing::scratch_dir() / "faceless_then_face";
  fs::create_directories(dir);
  const cv::Mat face = cv::imread(std::string(MBASIC_TEST_DATA) + "/camera/synthetic_talk_0.png", cv::IMREAD_COLOR);
  ASSERT_FALSE(face.empty());
  const cv::Mat wall(face.size(), CV_8UC3, cv::Scalar(150, 150, 150));
  char name[32];
  for (int k = 0; k < 40; ++k) {
    std::snprintf(name, sizeof name, "%s_%02d.png", k < 30 ? "a" : "b", k);
    ASSERT_TRUE(cv::imwrite((dir / name).string(), k < 30 ? wall : face));
  }
  for (const std::string skip : {"4", "0"}) {
    const fs::path truth = mbasic::testing::scratch_dir() / ("faceless_truth_" + skip + ".jsonl");
    const Outcome e =
        run("mbasic-encoder", {"--source", "images:" + dir.string(), "--calibration-frames", "3", "--control",
                               "127.0.0.1:" + std::to_string(free_tcp_port()), "--stats-interval", "0",
                               "--no-face-skip", skip, "--truth-out", truth.string()});
    ASSERT_EQ(e.exit_code, 0) << e.err;
    std::vector<bool> searched, face_found;
    std::ifstream in(truth);
    for (std::string line; std::getline(in, line);) {
      const auto j = nlohmann::json::parse(line);
      if (!j.contains("index")) continue;
      searched.push_back(
          !(j.contains("error") && j["error"].get<std::string>().find("not searched") != std::string::npos));
      face_found.push_back(j.contains("points"));
    }
    ASSERT_EQ(searched.size(), 40u) << e.err;  // every image streamed, in order
    const auto searched_faceless = std::count(searched.begin(), searched.begin() + 30, true);
    const auto first_face = std::find(face_found.begin(), face_found.end(), true) - face_found.begin();
    if (skip == "4") {
      EXPECT_LE(searched_faceless, 10) << "of 30";
      EXPECT_GE(searched_faceless, 6);
      EXPECT_LE(first_face, 34);
    } else {
      EXPECT_EQ(searched_faceless, 30);
      EXPECT_EQ(first_face, 30);
    }
    EXPECT_GE(first_face, 30);
    for (auto k = static_cast<std::size_t>(first_face); k < 40; ++k) EXPECT_TRUE(face_found[k]) << "frame " << k;
    EXPECT_NE(e.err.find("\"not_searched\":" + std::to_string(30 - searched_faceless + (first_face - 30))),
              std::string::npos)
        << e.err;
  }
}

// pfpe+dlib in the daemon on a photograph the paper's steps find no face in: dlib answers
// every frame, and the summary and each frame's line say so.
TEST(Daemons, FramesTheFallbackAnsweredAreCounted) {
  const fs::path dir = mbasic::testing::scratch_dir() / "fallback_faces";
  fs::create_directories(dir);
  const cv::Mat photo =
      cv::imread("/usr/share/doc/libdlib19.1/examples/faces/Tom_Cruise_avp_2014_4.jpg", cv::IMREAD_COLOR);
  ASSERT_FALSE(photo.empty()) << "libdlib-data's example photographs";
  for (int k = 0; k < 6; ++k) ASSERT_TRUE(cv::imwrite((dir / ("f_" + std::to_string(k) + ".png")).string(), photo));
  const fs::path truth = mbasic::testing::scratch_dir() / "fallback_truth.jsonl";
  const Outcome e =
      run("mbasic-encoder",
          {"--source", "images:" + dir.string(), "--calibration-frames", "3", "--extractor", "pfpe+dlib", "--control",
           "127.0.0.1:" + std::to_string(free_tcp_port()), "--stats-interval", "0", "--truth-out", truth.string()});
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_NE(e.err.find("\"by_fallback\":6"), std::string::npos) << e.err;
  int lines = 0, by_fallback = 0;
  std::ifstream in(truth);
  for (std::string line; std::getline(in, line);) {
    const auto j = nlohmann::json::parse(line);
    if (!j.contains("index")) continue;
    ++lines;
    by_fallback += j.value("from_fallback", false) ? 1 : 0;
  }
  EXPECT_EQ(lines, 6);
  EXPECT_EQ(by_fallback, 6);
}

TEST(Daemons, WrongKeyIsRefusedWithExit10) {
  const std::string ka = write_key("a", '1'), kb = write_key("b", '2');
  const std::string port = std::to_string(free_tcp_port());
  mbasic::testing::Process enc(std::string(MBASIC_BIN_DIR) + "/mbasic-encoder",
                               {"--source", "synthetic:talk", "--frames", "30", "--control", "127.0.0.1:" + port,
                                "--key", ka, "--wait-decoders", "1", "--stats-interval", "0"});
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  const Outcome dec = run("mbasic-decoder", {"--connect", "127.0.0.1:" + port, "--key", kb, "--render", "none"});
  EXPECT_EQ(dec.exit_code, 10) << dec.err;
  EXPECT_NE(dec.err.find("auth"), std::string::npos) << dec.err;
  // The encoder goes on waiting for a decoder with the right key: stop it with one.
  const Outcome ok = run("mbasic-decoder", {"--connect", "127.0.0.1:" + port, "--key", ka, "--render", "none"});
  const auto re = enc.wait();
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_EQ(re.exit_code, 0) << re.err;
}

// An encoder waiting for two decoders, and the two decoders: their outcomes, encoder last.
std::array<Outcome, 3> encoder_and_two_decoders(const std::vector<std::string>& enc_args,
                                                const std::vector<std::string>& dec_args) {
  mbasic::testing::Process enc(std::string(MBASIC_BIN_DIR) + "/mbasic-encoder", enc_args);
  EXPECT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  mbasic::testing::Process a(std::string(MBASIC_BIN_DIR) + "/mbasic-decoder", dec_args);
  mbasic::testing::Process b(std::string(MBASIC_BIN_DIR) + "/mbasic-decoder", dec_args);
  auto ra = a.wait();
  auto rb = b.wait();
  return {ra, rb, enc.wait()};
}

// --wait-decoders waits for each decoder's first report (it can receive the stream), not for
// the handshake's end: a decoder that finished the handshake but has not reported gets no
// frame; once it reports, the stream comes, from a key frame. The decoder here is the test,
// with a report period of a minute, so only report_now can make it ready.
TEST(Daemons, TheEncoderWaitsForTheDecodersFirstReport) {
  const std::string port = std::to_string(free_tcp_port());
  mbasic::testing::Process enc(std::string(MBASIC_BIN_DIR) + "/mbasic-encoder",
                               {"--source", "synthetic:talk", "--frames", "10", "--control", "127.0.0.1:" + port,
                                "--wait-decoders", "1", "--stats-interval", "0"});
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  boost::asio::io_context io;
  auto media =
      mbasic::transport::MediaReceiver::open(io, mbasic::transport::parse_endpoint("127.0.0.1:0", true).value());
  ASSERT_TRUE(media.ok()) << media.error().message;
  int datagrams = 0;
  (*media)->start([&](std::span<const std::uint8_t>, const mbasic::transport::Endpoint&) { ++datagrams; });
  bool established = false;
  mbasic::transport::ControlClient::Callbacks cb;
  cb.on_established = [&](const mbasic::protocol::SessionParams&, const mbasic::protocol::Calibration&,
                          std::optional<mbasic::protocol::Key>) { established = true; };
  mbasic::protocol::ControlTimeouts timeouts;
  timeouts.report_interval = std::chrono::seconds(60);
  auto client =
      mbasic::transport::ControlClient::connect(io, mbasic::transport::parse_endpoint("127.0.0.1:" + port).value(),
                                                std::nullopt, (*media)->local_endpoint().port, timeouts, cb);
  const auto run_for = [&](std::chrono::milliseconds limit, auto done) {
    const auto end = std::chrono::steady_clock::now() + limit;
    while (!done() && std::chrono::steady_clock::now() < end) io.run_for(std::chrono::milliseconds(10));
    return done();
  };
  ASSERT_TRUE(run_for(std::chrono::milliseconds(10000), [&] { return established; }));
  run_for(std::chrono::milliseconds(1000), [] { return false; });
  EXPECT_EQ(datagrams, 0) << "frames sent to a decoder that had not said it was ready";
  client->report_now();
  EXPECT_TRUE(run_for(std::chrono::milliseconds(30000), [&] { return datagrams >= 10; })) << datagrams;
  const Outcome e = enc.wait();
  EXPECT_EQ(e.exit_code, 0) << e.err;
  EXPECT_NE(e.err.find("\"sent\":10"), std::string::npos) << e.err;
  EXPECT_NE(e.err.find(" ready\n"), std::string::npos) << e.err;  // its log says when
}

TEST(Daemons, TwoDecodersGetTheWholeStream) {
  const std::string port = std::to_string(free_tcp_port());
  const auto [ra, rb, re] =
      encoder_and_two_decoders({"--source", "synthetic:talk", "--frames", "60", "--control", "127.0.0.1:" + port,
                                "--wait-decoders", "2", "--stats-interval", "0"},
                               {"--connect", "127.0.0.1:" + port, "--render", "none", "--stats-interval", "0"});
  EXPECT_EQ(re.exit_code, 0) << re.err;
  for (const auto* r : {&ra, &rb}) {
    EXPECT_EQ(r->exit_code, 0) << r->err;
    EXPECT_NE(r->err.find("\"decoded\":60"), std::string::npos) << r->err;
  }
}

// An encoder restart is a new session (new SSRC, new nonce): a decoder with --reconnect,
// started before any encoder, follows the first and then the second.
TEST(Daemons, ReconnectFollowsARestartedEncoder) {
  const std::string port = std::to_string(free_tcp_port());
  const std::string bin_dir = MBASIC_BIN_DIR;
  mbasic::testing::Process dec(bin_dir + "/mbasic-decoder",
                               {"--connect", "127.0.0.1:" + port, "--render", "none", "--reconnect", "--stop-after",
                                "50", "--stats-interval", "0"});
  const std::vector<std::string> enc_args = {
      "--source", "synthetic:talk",   "--frames", "30", "--control", "127.0.0.1:" + port, "--wait-decoders",
      "1",        "--stats-interval", "0"};
  const auto first = run("mbasic-encoder", enc_args);
  EXPECT_EQ(first.exit_code, 0) << first.err;
  const auto second = run("mbasic-encoder", enc_args);
  EXPECT_EQ(second.exit_code, 0) << second.err;
  const auto rd = dec.wait();
  EXPECT_EQ(rd.exit_code, 0) << rd.err;
  EXPECT_NE(rd.err.find("\"decoded\":50"), std::string::npos) << rd.err;
  // Two sessions, two SSRCs.
  std::size_t sessions = 0;
  for (std::size_t at = rd.err.find("established"); at != std::string::npos; at = rd.err.find("established", at + 1))
    ++sessions;
  EXPECT_EQ(sessions, 2u) << rd.err;
}

TEST(Daemons, SigtermEndsBothCleanly) {
  const std::string port = std::to_string(free_tcp_port());
  mbasic::testing::Process enc(
      std::string(MBASIC_BIN_DIR) + "/mbasic-encoder",
      {"--source", "synthetic:talk", "--control", "127.0.0.1:" + port, "--stats-interval", "0"});
  ASSERT_TRUE(enc.wait_for_err("control on ", std::chrono::seconds(60))) << enc.err_so_far();
  mbasic::testing::Process dec(std::string(MBASIC_BIN_DIR) + "/mbasic-decoder",
                               {"--connect", "127.0.0.1:" + port, "--render", "none", "--stats-interval", "0"});
  // Once the session is up, a few frames' worth of decoding, then the signal.
  ASSERT_TRUE(dec.wait_for_err("established", std::chrono::seconds(60))) << dec.err_so_far();
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  dec.signal(SIGTERM);
  const auto rd = dec.wait();
  EXPECT_EQ(rd.exit_code, 0) << rd.err;
  EXPECT_NE(rd.err.find("\"decoded\":"), std::string::npos) << rd.err;  // its summary
  enc.signal(SIGINT);
  const auto re = enc.wait();
  EXPECT_EQ(re.exit_code, 0) << re.err;
  EXPECT_NE(re.err.find("\"captured\":"), std::string::npos) << re.err;
}

// A peer that speaks another control protocol version: the decoder says so and exits 11.
TEST(Daemons, AnotherProtocolVersionIsExit11) {
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor acceptor(io, {boost::asio::ip::make_address("127.0.0.1"), 0});
  const std::string port = std::to_string(acceptor.local_endpoint().port());
  std::thread peer([&] {
    boost::asio::ip::tcp::socket s(io);
    acceptor.accept(s);
    mbasic::protocol::Hello hello;
    hello.version = 99;
    const auto bytes = mbasic::protocol::serialize(mbasic::protocol::ControlMessage{hello});
    boost::system::error_code ec;
    boost::asio::write(s, boost::asio::buffer(bytes), ec);
    std::array<char, 512> sink{};
    while (!ec) s.read_some(boost::asio::buffer(sink), ec);  // until the decoder hangs up
  });
  const Outcome r = run("mbasic-decoder", {"--connect", "127.0.0.1:" + port, "--render", "none"});
  peer.join();
  EXPECT_EQ(r.exit_code, 11) << r.err;
  EXPECT_NE(r.err.find("version"), std::string::npos) << r.err;
}

// An encoder whose session names a "multicast group" that is not one: the decoder says so
// and exits 11 (the peer's data is unusable), instead of joining nothing and waiting.
TEST(Daemons, AnEncodersGroupThatIsNoMulticastAddressIsExit11) {
  boost::asio::io_context io;
  mbasic::transport::ControlServer::Config cfg;
  cfg.listen = mbasic::transport::parse_endpoint("127.0.0.1:0", true).value();
  cfg.params.ssrc = 0x1234;
  cfg.params.secure = false;
  cfg.params.multicast_group = "10.1.2.3";
  cfg.calibration.fx = cfg.calibration.fy = 640;
  cfg.calibration.cx = 319.5;
  cfg.calibration.cy = 239.5;
  cfg.calibration.width = 640;
  cfg.calibration.height = 480;
  auto server = mbasic::transport::ControlServer::start(io, cfg, {});
  ASSERT_TRUE(server.ok()) << server.error().message;
  const std::string port = std::to_string((*server)->local_endpoint().port);
  mbasic::testing::Process dec(std::string(MBASIC_BIN_DIR) + "/mbasic-decoder",
                               {"--connect", "127.0.0.1:" + port, "--render", "none", "--stats-interval", "0"});
  Outcome r;
  std::atomic<bool> done{false};
  std::thread waiter([&] {
    r = dec.wait();
    done = true;
  });
  // Serve the handshake until the decoder leaves; one that waits on is stopped (and fails).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (!done && std::chrono::steady_clock::now() < deadline) io.run_for(std::chrono::milliseconds(50));
  if (!done) dec.signal(SIGTERM);
  waiter.join();
  EXPECT_EQ(r.exit_code, 11) << r.err;
  EXPECT_NE(r.err.find("not a multicast address"), std::string::npos) << r.err;
}

TEST(Daemons, PortInUseIsExit9) {
  boost::asio::io_context io;
  boost::asio::ip::tcp::acceptor busy(io, {boost::asio::ip::make_address("127.0.0.1"), 0});
  const std::string port = std::to_string(busy.local_endpoint().port());
  const Outcome r =
      run("mbasic-encoder", {"--source", "synthetic:talk", "--frames", "5", "--control", "127.0.0.1:" + port});
  EXPECT_EQ(r.exit_code, 9) << r.err;
}

// An address this machine does not have (TEST-NET-1): exit 9 with the reason, both sides.
TEST(Daemons, AddressThatDoesNotExistIsExit9) {
  const std::string key = write_key("net", '3');
  Outcome r = run("mbasic-encoder",
                  {"--source", "synthetic:talk", "--frames", "5", "--control", "192.0.2.1:5005", "--key", key});
  EXPECT_EQ(r.exit_code, 9) << r.err;
  EXPECT_NE(r.err.find("192.0.2.1"), std::string::npos) << r.err;
  r = run("mbasic-decoder", {"--connect", "127.0.0.1:5005", "--listen", "192.0.2.1:0", "--render", "none"});
  EXPECT_EQ(r.exit_code, 9) << r.err;
}

TEST(Daemons, KeylessNonLoopbackIsRefusedAndMissingKeyFileIsExit10) {
  Outcome r = run("mbasic-encoder", {"--source", "synthetic:talk", "--frames", "5", "--control", "0.0.0.0:0"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  r = run("mbasic-decoder", {"--connect", "192.0.2.1:5005", "--render", "none"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  r = run("mbasic-decoder", {"--connect", "127.0.0.1:5005", "--key", "/nonexistent.key"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  r = run("mbasic-decoder", {"--connect", "not-an-address"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
}

// A key file its group or others can read is refused by both daemons, with the fix in the
// message; the wrong length too. Mode 600 and 400 are taken.
TEST(Daemons, AKeyFileOpenToOthersOrOfTheWrongLengthIsExit10) {
  const std::string key = write_key("open", '7');
  fs::permissions(key, fs::perms::owner_read | fs::perms::owner_write | fs::perms::group_read | fs::perms::others_read,
                  fs::perm_options::replace);
  Outcome r =
      run("mbasic-encoder", {"--source", "synthetic:talk", "--frames", "5", "--key", key, "--stats-interval", "0"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  EXPECT_NE(r.err.find("chmod 600"), std::string::npos) << r.err;
  fs::permissions(key, fs::perms::owner_read | fs::perms::group_read, fs::perm_options::replace);
  r = run("mbasic-decoder", {"--connect", "127.0.0.1:5005", "--key", key, "--render", "none"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  EXPECT_NE(r.err.find("mode 0440"), std::string::npos) << r.err;
  const fs::path short_key = mbasic::testing::scratch_dir() / "short.key";
  std::ofstream(short_key) << std::string(62, 'a') << "\n";
  fs::permissions(short_key, fs::perms::owner_read, fs::perm_options::replace);
  r = run("mbasic-decoder", {"--connect", "127.0.0.1:5005", "--key", short_key.string(), "--render", "none"});
  EXPECT_EQ(r.exit_code, 10) << r.err;
  EXPECT_NE(r.err.find("64 hexadecimal digits"), std::string::npos) << r.err;
}

// One multicast stream (IPv4, on lo) to two decoders, which learn the group from the
// session parameters and join it.
TEST(Daemons, MulticastStreamReachesTwoDecoders) {
  const std::string key = write_key("mc4", '4');
  const std::string port = std::to_string(free_tcp_port());
  const std::string group = "239.255.71.3:" + std::to_string(free_tcp_port());
  const auto [ra, rb, re] = encoder_and_two_decoders(
      {"--source", "synthetic:talk", "--frames", "60", "--control", "127.0.0.1:" + port, "--key", key, "--multicast",
       group, "--multicast-interface", "127.0.0.1", "--wait-decoders", "2", "--stats-interval", "0"},
      {"--connect", "127.0.0.1:" + port, "--key", key, "--multicast-interface", "lo", "--render", "none",
       "--stats-interval", "0"});
  EXPECT_EQ(re.exit_code, 0) << re.err;
  EXPECT_NE(re.err.find("media to multicast group 239.255.71.3"), std::string::npos) << re.err;
  for (const auto* r : {&ra, &rb}) {
    EXPECT_EQ(r->exit_code, 0) << r->err;
    EXPECT_NE(r->err.find("joined multicast group 239.255.71.3"), std::string::npos) << r->err;
    EXPECT_NE(r->err.find("\"decoded\":60"), std::string::npos) << r->err;
    EXPECT_NE(r->err.find("\"rejected\":0"), std::string::npos) << r->err;
  }
}

TEST(Daemons, BadMulticastFlagsAreRefused) {
  const std::string key = write_key("mcbad", '5');
  const std::vector<std::string> base = {"--source", "synthetic:talk", "--frames", "5", "--control", "127.0.0.1:0"};
  auto encoder = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = base;
    args.insert(args.end(), extra.begin(), extra.end());
    return run("mbasic-encoder", args);
  };
  Outcome r = encoder({"--multicast", "10.1.2.3:5004", "--key", key});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  EXPECT_NE(r.err.find("not a multicast address"), std::string::npos) << r.err;
  r = encoder({"--multicast", "239.1.2.3:5004"});  // a group reaches the LAN: a key or --insecure
  EXPECT_EQ(r.exit_code, 10) << r.err;
  r = encoder({"--multicast", "239.1.2.3:5004", "--key", key, "--multicast-interface", "nosuchif0"});
  EXPECT_EQ(r.exit_code, 9) << r.err;
  EXPECT_NE(r.err.find("nosuchif0"), std::string::npos) << r.err;
  r = encoder({"--multicast-interface", "lo"});
  EXPECT_EQ(r.exit_code, 2) << r.err;
  r = run("mbasic-decoder", {"--connect", "127.0.0.1:5005", "--multicast-interface", "192.0.2.55", "--render", "none"});
  EXPECT_EQ(r.exit_code, 9) << r.err;
  EXPECT_NE(r.err.find("no interface has the address 192.0.2.55"), std::string::npos) << r.err;
}

// IPv6 multicast needs a multicast-capable link (lo is not one for IPv6): a veth pair in a
// private network namespace is a two-port LAN. The outer test builds it with unshare and ip,
// then runs the inner test (disabled otherwise) inside it.
TEST(DaemonsNetns, DISABLED_Ipv6MulticastAcrossAVethPair) {
  const std::string key = write_key("mc6", '6');
  const std::string port = std::to_string(free_tcp_port());
  const auto [ra, rb, re] = encoder_and_two_decoders(
      {"--source", "synthetic:talk", "--frames", "60", "--control", "[fd00:77::1]:" + port, "--key", key, "--multicast",
       "[ff15::77]:5004", "--multicast-interface", "mbv0", "--wait-decoders", "2", "--stats-interval", "0"},
      {"--connect", "[fd00:77::1]:" + port, "--key", key, "--listen", "[::]:0", "--multicast-interface", "mbv1",
       "--render", "none", "--stats-interval", "0"});
  EXPECT_EQ(re.exit_code, 0) << re.err;
  for (const auto* r : {&ra, &rb}) {
    EXPECT_EQ(r->exit_code, 0) << r->err;
    EXPECT_NE(r->err.find("joined multicast group [ff15::77]:5004"), std::string::npos) << r->err;
    EXPECT_NE(r->err.find("\"decoded\":60"), std::string::npos) << r->err;
    EXPECT_NE(r->err.find("\"lost\":0"), std::string::npos) << r->err;
  }
}

TEST(Daemons, Ipv6MulticastInAPrivateNetworkNamespace) {
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  const std::string setup =
      "set -e; ip link set lo up; ip link add mbv0 type veth peer name mbv1; "
      "sysctl -qw net.ipv6.conf.mbv0.accept_dad=0 net.ipv6.conf.mbv1.accept_dad=0; "
      "ip link set mbv0 up; ip link set mbv1 up; "
      "ip -6 addr add fd00:77::1/64 dev mbv0 nodad; ip -6 addr add fd00:77::2/64 dev mbv1 nodad; "
      "exec \"$0\" --gtest_also_run_disabled_tests --gtest_filter=DaemonsNetns.DISABLED_Ipv6MulticastAcrossAVethPair";
  const Outcome r = mbasic::testing::run_process("unshare", {"--net", "/bin/sh", "-c", setup, self});
  EXPECT_EQ(r.exit_code, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("[  PASSED  ] 1 test"), std::string::npos) << r.out << r.err;
}

}  // namespace
