#include <gtest/gtest.h>

#include "mbasic/common/version.hpp"
#include "mbasic/decoder.hpp"
#include "mbasic/encoder.hpp"

namespace mbasic {
namespace {

TEST(EncoderCommandLine, DefaultsAndFlags) {
  auto r = encoder::parse_command_line({});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->options.source, "synthetic");
  r = encoder::parse_command_line({"--source", "v4l2:/dev/video0", "--log-level", "debug"});
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->options.source, "v4l2:/dev/video0");
  EXPECT_EQ(r->options.log_level, "debug");
  EXPECT_FALSE(r->exit_now);
  // --smooth serves the capture pipeline too; --multicast with its companions.
  r = encoder::parse_command_line({"--smooth", "--multicast", "239.255.0.1:5004", "--multicast-ttl", "2"});
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(r->options.smooth);
  EXPECT_EQ(r->options.multicast, "239.255.0.1:5004");
  EXPECT_EQ(r->options.multicast_ttl, 2);
  EXPECT_EQ(r->options.no_face_skip, 4);
  r = encoder::parse_command_line({"--extractor", "pfpe+dlib", "--no-face-skip", "0"});
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->options.extractor, "pfpe+dlib");
  EXPECT_EQ(r->options.no_face_skip, 0);
  // The codec's: the step, the rate-distortion weight, the bitstream, frames a datagram.
  r = encoder::parse_command_line(
      {"--quant", "1", "--rd-lambda", "0.3", "--codec-version", "1", "--frames-per-packet", "3"});
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->options.quant_step, 1.0);
  EXPECT_EQ(r->options.rd_lambda, 0.3);
  EXPECT_EQ(r->options.codec_version, 1u);
  EXPECT_EQ(r->options.frames_per_packet, 3);
  // The eyes travel when asked (off by default), with auto where the extractor finds them (the
  // mesh, the truth), never where it does not (pfpe); the lip contour beside them.
  r = encoder::parse_command_line({"--extractor", "mesh"});
  EXPECT_EQ(r->options.profile, PointProfile::paper);
  r = encoder::parse_command_line({"--extractor", "mesh", "--eyes", "on"});
  EXPECT_EQ(r->options.profile, PointProfile::eyes);
  r = encoder::parse_command_line({"--extractor", "truth", "--profile", "1", "--eyes", "auto"});
  EXPECT_EQ(r->options.profile, PointProfile::lip_contour_eyes);
  r = encoder::parse_command_line({"--extractor", "pfpe", "--eyes", "auto"});
  EXPECT_EQ(r->options.profile, PointProfile::paper);
  r = encoder::parse_command_line({"--extractor", "mesh-plain"});
  EXPECT_EQ(r->options.profile, PointProfile::paper);
}

TEST(EncoderCommandLine, HelpAndVersionExitAtOnce) {
  auto r = encoder::parse_command_line({"--help"});
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(r->exit_now);
  EXPECT_NE(r->text.find("--source"), std::string::npos);
  r = encoder::parse_command_line({"--version"});
  ASSERT_TRUE(r.ok());
  EXPECT_NE(r->text.find(kVersion), std::string::npos);
}

TEST(EncoderCommandLine, BadFlagsAreParseErrors) {
  for (const auto& args : std::vector<std::vector<std::string>>{{"--no-such-flag"},
                                                                {"--log-level", "loud"},
                                                                {"--source"},
                                                                {"--json"},
                                                                {"--multicast-ttl", "0"},
                                                                {"--smooth", "--extractor", "truth"},
                                                                {"--no-face-skip", "-1"},
                                                                {"--no-face-skip", "many"},
                                                                {"--extractor", "dlib+pfpe"},
                                                                {"--frames-per-packet", "0"},
                                                                {"--frames-per-packet", "9"},
                                                                {"--rd-lambda", "-1"},
                                                                {"--codec-version", "3"},
                                                                {"--quant", "5"},
                                                                {"--quant", "0.3"},
                                                                {"--eyes", "on", "--extractor", "pfpe"},
                                                                {"--eyes", "maybe"},
                                                                {"--profile", "2"}}) {
    const auto r = encoder::parse_command_line(args);
    ASSERT_FALSE(r.ok()) << args[0];
    EXPECT_EQ(r.error().code, ErrorCode::parse_error);
    EXPECT_NE(r.error().message.find("mbasic-encoder"), std::string::npos);
  }
}

TEST(DecoderCommandLine, FlagsAndErrors) {
  auto r = decoder::parse_command_line({"--listen", "[::1]:6000"});
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->options.listen, "[::1]:6000");
  r = decoder::parse_command_line({"--bogus"});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::parse_error);
}

}  // namespace
}  // namespace mbasic
