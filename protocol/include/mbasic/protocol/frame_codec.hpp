#pragma once
// The feature point frame codec: one frame of 22 points + optional chin (profile 0; profile 1
// adds the lip contour's 16), their validity and the capture timestamp, as key frames
// (version 2: residuals against a neutral face template, arithmetic coded; version 1: raw
// bit fields) and predicted frames (residuals against an alpha-beta predictor and the
// head's motion, run on what the decoder holds, arithmetic coded); one or more frames a
// payload. Bit-exact layout and the rules for malformed input: docs/protocol.md.
//
// Pure: bytes in, structs out. No sockets, no clock, no logging.

#include <array>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "mbasic/common/feature_points.hpp"
#include "mbasic/common/result.hpp"
#include "mbasic/protocol/arithmetic_coder.hpp"

namespace mbasic::protocol {

// Version 2 (the default) codes key frames against a neutral face template, predicts with the
// head's rigid motion and flags points that did not move; version 1 stays decodable and
// selectable (CodecSettings::version) for old recordings and for comparison.
inline constexpr unsigned kCodecVersion = 2;
inline constexpr unsigned kMinCodecVersion = 1;

using Profile = PointProfile;  // the payload's profile field (docs/protocol.md section 7)
enum class FrameType : std::uint8_t { key = 0, predicted = 1 };

// What protects a decoder from hostile bytes; the fuzzers set these too.
struct CodecLimits {
  std::size_t max_payload_bytes = 1100;  // a datagram stays under 1200 with RTP and tag
  double max_abs_coordinate_px = 32768;  // |x|, |y| of any point
};

struct CodecSettings {
  unsigned version = kCodecVersion;  // 1 or 2: the bitstream written (decoders read both)
  // In (0, 4], a multiple of 1/64 px. 1/4 keeps the decoder's pose from exact points as
  // before (docs/benchmarks.md, "truth_streams": 1 px with rd_lambda 0.3 is the low-rate
  // point, half the rate, but 3.5 degrees of rotation error from the camera's true points).
  double quant_step_px = 0.25;
  double key_interval_s = 1.0;       // a key frame at least this often, in (0, 60]
  Profile profile = Profile::paper;  // which points travel; the others are dropped
  // Encoder only: what a bit is worth in squared quantization steps when choosing a predicted
  // frame's residuals (0: round each to the nearest step), in [0, 100]. In steps, so a rate
  // control that moves the step moves the choice with it.
  double rd_lambda = 0.15;
  CodecLimits limits;
};
Result<void> validate(const CodecSettings& settings);

inline constexpr std::uint32_t kRtpClockHz = 90000;

// One frame as the codec sees it. Confidences are not transmitted.
struct Frame {
  FeaturePointSet points;
  std::uint32_t timestamp = 0;  // capture time, 90 kHz clock
};

struct EncodedFrame {
  std::vector<std::uint8_t> bytes;  // zero-padded to the byte
  std::size_t bits = 0;             // the frame's own bits, before the padding
  FrameType type = FrameType::key;
  std::uint8_t frame_number = 0;
};

// The fixed fields every payload starts with, readable without decoder state (for tools,
// the dissector's tests and the transport's marker bit).
struct PayloadHeader {
  unsigned version = 0;
  unsigned fixed_bits = 0;  // the fields every payload of this version starts with
  unsigned profile = 0;
  FrameType type = FrameType::key;
  std::uint8_t frame_number = 0;
  bool mask_present = false;
  std::uint64_t mask = 0;  // only when mask_present (always for key frames); bit i = point i
};
Result<PayloadHeader> parse_payload_header(std::span<const std::uint8_t> payload);

// Several frames in one payload (--frames-per-packet): their bits back to back, then the
// zero padding of the last byte. Every frame's length follows from its own bits (the raw
// fields and the arithmetic coder's exact end), so no lengths travel. Fails past the limit.
inline constexpr std::size_t kMaxFramesPerPayload = 8;
Result<std::vector<std::uint8_t>> join_frames(std::span<const EncodedFrame> frames, const CodecLimits& limits = {});

namespace detail {
// The state both sides keep identical: reconstruction, predictors and entropy contexts.
struct PointPredictor {
  std::int64_t position_q8 = 0;  // 1/256 quantum
  std::int64_t velocity_q8 = 0;
  bool seen = false;  // valid at least once since the key frame
};
struct SignedContexts {
  SymbolContext symbol;  // 0, +1, -1, ..., +7, -7, escape
};
inline constexpr std::size_t kContextClasses = 7;  // rigid, brows, lids, mouth, chin, lip contour, irises
struct CodecState {
  bool synced = false;
  unsigned version = kCodecVersion;
  Profile profile = Profile::paper;
  std::uint8_t frame_number = 0;
  std::uint32_t timestamp = 0;
  std::int64_t timestamp_delta = 0;
  unsigned quant_step_64 = 16;  // quantization step in 1/64 px
  std::uint64_t mask = 0;
  std::array<std::int32_t, 2 * kMaxPointCount> value{};  // reconstruction, in quanta
  std::array<PointPredictor, 2 * kMaxPointCount> predictor{};
  std::array<SignedContexts, 2 * kContextClasses> residual_ctx{};
  SignedContexts fresh_ctx{}, timestamp_ctx{};
  std::array<BitContext, kContextClasses> still_ctx{};  // version 2: "this point did not move"
  std::uint64_t hash() const noexcept;
  Frame frame() const;
};
}  // namespace detail

class FrameEncoder {
 public:
  static Result<FrameEncoder> create(const CodecSettings& settings);

  // Validates the points (finite, inside the limits), quantizes and codes them. A key frame
  // comes first, then whenever key_interval_s has passed or one was requested.
  Result<EncodedFrame> encode(const Frame& frame);
  void request_key_frame() noexcept { key_requested_ = true; }
  // A new quantization step (a multiple of 1/64 px in [1/64, 255/64], as CodecSettings'),
  // used from the next key frame on (the step travels in key frames); the rate control's.
  Result<void> set_quant_step(double step_px);
  double quant_step_px() const noexcept { return state_.quant_step_64 / 64.0; }

  // What the decoder holds after decoding the last frame: the encoder predicts from it.
  Frame reconstruction() const { return state_.frame(); }
  std::uint64_t state_hash() const noexcept { return state_.hash(); }
  const CodecSettings& settings() const noexcept { return settings_; }

 private:
  explicit FrameEncoder(const CodecSettings& s) : settings_(s) {}
  CodecSettings settings_;
  detail::CodecState state_;
  std::uint32_t last_key_timestamp_ = 0;
  bool key_requested_ = true;
  std::optional<unsigned> pending_step_64_;  // set_quant_step's, until a key frame carries it
};

class FrameDecoder {
 public:
  // profile: the session's (SessionParams); a payload of another profile is refused ([R3]).
  explicit FrameDecoder(CodecLimits limits = {}, Profile profile = Profile::paper)
      : limits_(limits), profile_(profile) {}

  // Decodes one payload. On any error the state is unchanged, and the error names the rule
  // of docs/protocol.md (Error::detail = n of [Rn]). A predicted frame whose reference is
  // not the last decoded frame is ErrorCode::missing_reference: wait for (or ask for) a key.
  Result<Frame> decode(std::span<const std::uint8_t> payload);
  // A payload of one or more frames (join_frames), decoded in order: the frames before a
  // refused one stay decoded, the refused one and what follows it are dropped (error names
  // the rule; the state is the last good frame's). decode() is the one-frame case.
  struct Decoded {
    std::vector<Frame> frames;
    std::vector<std::uint64_t> state_hashes;  // after each frame
    std::vector<FrameType> types;
    std::optional<Error> error;
  };
  Decoded decode_frames(std::span<const std::uint8_t> payload);
  // The transport saw packets go missing: predicted frames are refused until a key frame.
  void note_loss() noexcept { state_.synced = false; }
  bool needs_key_frame() const noexcept { return !state_.synced; }

  Frame reconstruction() const { return state_.frame(); }
  std::uint64_t state_hash() const noexcept { return state_.hash(); }

 private:
  // One frame starting at bit start: the state after it and, in end_bit, where it ends.
  Result<detail::CodecState> decode_one(std::span<const std::uint8_t> payload, std::size_t start, std::size_t& end_bit,
                                        FrameType& type) const;
  CodecLimits limits_;
  Profile profile_;
  detail::CodecState state_;
};

}  // namespace mbasic::protocol
