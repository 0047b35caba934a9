#include "mbasic/protocol/frame_codec.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <string>
#include <type_traits>

namespace mbasic::protocol {
namespace {

using detail::CodecState;
using detail::PointPredictor;
using detail::SignedContexts;

constexpr unsigned kHeaderTypeKey = 0, kHeaderTypePredicted = 1;
// The mask has one bit per point of the profile: 23 or 39.
unsigned mask_bits(Profile p) { return static_cast<unsigned>(point_count(p)); }
std::uint64_t profile_mask(Profile p) { return (std::uint64_t{1} << point_count(p)) - 1u; }
constexpr unsigned kOriginBits = 24;                // signed, two's complement
constexpr unsigned kMaxWidthBits = 24;
constexpr unsigned kMaxEscapePrefix = 32;
// Alpha-beta predictor gains in 1/256 (docs/protocol.md, "Prediction").
// Per context class (rigid, brows, lids, mouth, chin, lip contour): the rigid points and brows
// move with the head, smoothly, so they get slow gains that average the jitter away; lids and
// mouth move fast (blinks, speech) and get fast ones.
constexpr std::array<std::int64_t, detail::kContextClasses> kAlpha = {80, 80, 160, 160, 160, 160};
constexpr std::array<std::int64_t, detail::kContextClasses> kBeta = {10, 10, 48, 48, 48, 48};
// The other point of a left/right pair; the chin's partner is the right lower lip; a contour
// place's, its mirror on the same lip.
constexpr std::array<std::uint8_t, kMaxPointCount> kPartner = {1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12, 15, 14, 17, 16, 19, 18, 21, 20, 20,
                                                               30, 29, 28, 27, 26, 25, 24, 23, 38, 37, 36, 35, 34, 33, 32, 31};

Error rule_error(ErrorCode code, int rule, const std::string& what) {
  return make_error(code, "[R" + std::to_string(rule) + "] " + what, rule);
}

// Coding order: the rigid points first, so their common motion can steer the rest; the lip
// contour last (profile 0's order is profile 1's without it).
constexpr std::array<std::uint8_t, kMaxPointCount> kCodingOrder = [] {
  std::array<std::uint8_t, kMaxPointCount> order{};
  constexpr std::uint8_t rigid[] = {6, 7, 8, 9, 14, 15};
  std::size_t n = 0;
  for (auto r : rigid) order[n++] = r;
  for (std::uint8_t i = 0; i < kMaxPointCount; ++i) {
    bool is_rigid = false;
    for (auto r : rigid) is_rigid |= (r == i);
    if (!is_rigid) order[n++] = i;
  }
  return order;
}();

// Context class of each point: 0 rigid (eye corners, nostrils), 1 brows, 2 lids, 3 mouth,
// 4 chin, 5 lip contour (the grouping of common/feature_points.hpp, written out for the hot loop).
constexpr std::array<std::uint8_t, kMaxPointCount> kContextClass = {
    1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 2, 2, 2, 2, 0, 0, 3, 3, 3, 3, 3, 3, 4,
    5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5};

// 65536 / (n + 1), rounded: the shrunk mean divides by a multiply (a frame has at most 39
// points). Integer, so both sides compute the same prediction.
constexpr std::array<std::int64_t, kMaxPointCount + 1> kShrinkReciprocal = [] {
  std::array<std::int64_t, kMaxPointCount + 1> r{};
  for (std::size_t n = 0; n <= kMaxPointCount; ++n) r[n] = (65536 + (n + 1) / 2) / (n + 1);
  return r;
}();

// Quantizes a coordinate (|x / q| well inside int32), rounding half away from zero.
std::int32_t quantize(double x_over_q) {
  return x_over_q >= 0 ? static_cast<std::int32_t>(x_over_q + 0.5) : -static_cast<std::int32_t>(-x_over_q + 0.5);
}

std::int64_t round_q8(std::int64_t v_q8) { return (v_q8 + 128) >> 8; }  // arithmetic shift

// Encoder and decoder share one binarization: the encoder passes the value, the decoder
// receives it. Each side supplies symbol(value_for_encoder, ctx) and bypass(value).
struct EncodeSide {
  ArithmeticEncoder& coder;
  unsigned symbol(unsigned s, SymbolContext& ctx) { coder.encode_symbol(s, ctx); return s; }
  unsigned bypass(unsigned b) { coder.encode_bypass(b); return b; }
};
struct DecodeSide {
  ArithmeticDecoder& coder;
  unsigned symbol(unsigned, SymbolContext& ctx) { return coder.decode_symbol(ctx); }
  unsigned bypass(unsigned) { return coder.decode_bypass(); }
};

// Signed integer: one symbol of 16 on an adaptive distribution, ordered 0, +1, -1, ..., +7,
// -7, then the escape: a sign and an order-0 Exp-Golomb code of |v| - 8 on bypass bits.
// Returns false on an escape prefix longer than kMaxEscapePrefix (32).
constexpr unsigned kEscapeSymbol = SymbolContext::kSymbols - 1;
constexpr std::int64_t kEscapeBase = kEscapeSymbol / 2 + 1;  // 8: the smallest escaped magnitude

template <typename Side>
bool code_signed(Side& side, SignedContexts& ctx, std::int64_t& v) {
  constexpr bool encoding = std::is_same_v<Side, EncodeSide>;
  // What the encoder codes; the decoder's v is a placeholder it never reads.
  unsigned symbol_enc = 0;
  std::uint64_t magnitude_enc = 0;
  if constexpr (encoding) {
    magnitude_enc = v < 0 ? static_cast<std::uint64_t>(-v) : static_cast<std::uint64_t>(v);
    symbol_enc = magnitude_enc >= static_cast<std::uint64_t>(kEscapeBase) ? kEscapeSymbol
                 : v > 0 ? static_cast<unsigned>(2 * v - 1) : static_cast<unsigned>(-2 * v);
  }
  const unsigned symbol = side.symbol(symbol_enc, ctx.symbol);
  if (symbol != kEscapeSymbol) {
    const auto half = static_cast<std::int64_t>((symbol + 1) / 2);
    v = symbol & 1u ? half : -half;
    return true;
  }
  const unsigned negative = side.bypass(v < 0);
  std::uint64_t rest_plus_1 = 0;
  unsigned n_enc = 0;
  if constexpr (encoding) {
    rest_plus_1 = magnitude_enc - static_cast<std::uint64_t>(kEscapeBase) + 1;
    n_enc = static_cast<unsigned>(std::bit_width(rest_plus_1)) - 1;
  }
  unsigned n = 0;
  while (side.bypass(n < n_enc)) {
    if (++n > kMaxEscapePrefix) return false;
  }
  std::uint64_t r = 1;
  for (unsigned i = n; i-- > 0;) r = (r << 1) | side.bypass((rest_plus_1 >> i) & 1u);
  const auto mag = static_cast<std::int64_t>(r - 1) + kEscapeBase;
  v = negative ? -mag : mag;
  return true;
}

void reset_for_key(CodecState& s) {
  s.predictor = {};
  s.residual_ctx = {};
  s.fresh_ctx = {};
  s.timestamp_ctx = {};
  s.timestamp_delta = 0;
}

// The body of a predicted frame, shared by both sides. `values` holds the new frame's
// quantized coordinates on the encoder side and receives them on the decoder side.
// new_mask: the mask of the new frame. Returns false on a malformed escape code.
template <typename Side>
bool code_predicted_body(Side& side, CodecState& s, std::uint64_t new_mask,
                         std::int64_t& timestamp_dd,
                         std::array<std::int32_t, 2 * kMaxPointCount>& values) {
  if (!code_signed(side, s.timestamp_ctx, timestamp_dd)) return false;
  // Points that left the mask lose their velocity: when they come back, hold position.
  for (std::size_t i = 0; i < kMaxPointCount; ++i)
    if (!((new_mask >> i) & 1u))
      for (int a = 0; a < 2; ++a) s.predictor[2 * i + a].velocity_q8 = 0;

  std::array<std::int64_t, 2> innovation_sum{0, 0};
  std::array<std::int64_t, 2> coded_sum{0, 0};
  std::int64_t coded_count = 0;
  // Innovation of each point coded so far in this frame (x, y), for its partner.
  std::array<std::int64_t, 2 * kMaxPointCount> innovation{};
  std::uint64_t coded_mask = 0;
  for (std::uint8_t point : kCodingOrder) {
    if (!((new_mask >> point) & 1u)) continue;
    const std::size_t cls = kContextClass[point];
    for (int a = 0; a < 2; ++a) {
      const std::size_t k = 2 * point + a;
      PointPredictor& p = s.predictor[k];
      std::int64_t v = values[k];
      if (p.seen) {
        const std::int64_t pred_q8 = p.position_q8 + p.velocity_q8;
        // Common motion: the shrunk mean innovation of the points already coded in this
        // frame, averaged with the partner point's innovation when the partner is coded.
        std::int64_t offset_q8 = (innovation_sum[a] * kShrinkReciprocal[coded_count]) >> 16;
        const std::uint8_t partner = kPartner[point];
        if ((coded_mask >> partner) & 1u) offset_q8 = (offset_q8 + innovation[2 * partner + a]) / 2;
        const std::int64_t pred = round_q8(pred_q8 + offset_q8);
        std::int64_t residual = v - pred;
        if (!code_signed(side, s.residual_ctx[2 * cls + a], residual)) return false;
        v = pred + residual;
        const std::int64_t e = v * 256 - pred_q8;
        p.position_q8 = pred_q8 + ((kAlpha[cls] * e) >> 8);
        p.velocity_q8 += (kBeta[cls] * e) >> 8;
        innovation_sum[a] += e;
        innovation[k] = e;
      } else {
        // First sight since the key frame: predict the mean of what this frame coded so far.
        const std::int64_t pred = coded_count ? coded_sum[a] / coded_count : 0;
        std::int64_t residual = v - pred;
        if (!code_signed(side, s.fresh_ctx, residual)) return false;
        v = pred + residual;
        p.position_q8 = v * 256;
        p.velocity_q8 = 0;
        p.seen = true;
      }
      values[k] = static_cast<std::int32_t>(std::clamp<std::int64_t>(v, INT32_MIN, INT32_MAX));
      coded_sum[a] += v;
    }
    coded_mask |= std::uint64_t{1} << point;
    ++coded_count;
  }
  return true;
}

unsigned bits_for(std::uint32_t span) { return span ? static_cast<unsigned>(std::bit_width(span)) : 0; }

}  // namespace

// ---------------------------------------------------------------------------------------

Result<void> validate(const CodecSettings& s) {
  const double q64 = s.quant_step_px * 64.0;
  if (!std::isfinite(q64) || q64 < 1.0 || q64 > 255.0 || std::abs(q64 - std::round(q64)) > 1e-9)
    return make_error(ErrorCode::invalid_argument,
                      "codec: quantization step must be a multiple of 1/64 px in [1/64, 255/64]");
  if (!std::isfinite(s.key_interval_s) || s.key_interval_s <= 0.0 || s.key_interval_s > 60.0)
    return make_error(ErrorCode::invalid_argument, "codec: key interval must be in (0, 60] s");
  if (s.limits.max_payload_bytes < 16 || s.limits.max_payload_bytes > 65000)
    return make_error(ErrorCode::invalid_argument, "codec: max payload must be in [16, 65000] bytes");
  if (!std::isfinite(s.limits.max_abs_coordinate_px) || s.limits.max_abs_coordinate_px <= 0.0 ||
      s.limits.max_abs_coordinate_px > 65536.0)
    return make_error(ErrorCode::invalid_argument, "codec: coordinate limit must be in (0, 65536] px");
  return {};
}

std::uint64_t detail::CodecState::hash() const noexcept {
  // FNV-1a over every field, in a fixed order and width.
  std::uint64_t h = 0xcbf29ce484222325ull;
  auto mix = [&h](std::uint64_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) {
      h ^= (v >> (8 * i)) & 0xFFu;
      h *= 0x100000001b3ull;
    }
  };
  mix(synced, 1);
  mix(static_cast<std::uint64_t>(profile), 1);
  mix(frame_number, 1);
  mix(timestamp, 4);
  mix(static_cast<std::uint64_t>(timestamp_delta), 8);
  mix(quant_step_64, 1);
  mix(mask, 8);
  for (auto v : value) mix(static_cast<std::uint32_t>(v), 4);
  for (const auto& p : predictor) {
    mix(static_cast<std::uint64_t>(p.position_q8), 8);
    mix(static_cast<std::uint64_t>(p.velocity_q8), 8);
    mix(p.seen, 1);
  }
  auto mix_ctx = [&](const SignedContexts& c) {
    for (auto f : c.symbol.cdf) mix(static_cast<std::uint32_t>(f), 2);
    mix(c.symbol.count, 1);
  };
  for (const auto& c : residual_ctx) mix_ctx(c);
  mix_ctx(fresh_ctx);
  mix_ctx(timestamp_ctx);
  return h;
}

Frame detail::CodecState::frame() const {
  Frame f;
  f.timestamp = timestamp;
  const double q = quant_step_64 / 64.0;
  for (std::size_t i = 0; i < kMaxPointCount; ++i)
    if ((mask >> i) & 1u)
      f.points.set(static_cast<FeaturePointId>(i), Vec2(value[2 * i] * q, value[2 * i + 1] * q), 1.0f);
  return f;
}

// ---------------------------------------------------------------------------------------

Result<PayloadHeader> parse_payload_header(std::span<const std::uint8_t> payload) {
  BitReader r(payload);
  PayloadHeader h;
  h.version = r.get(2);
  h.profile = r.get(2);
  const unsigned type = r.get(2);
  h.mask_present = r.get_bit();
  const bool reserved = r.get_bit();
  h.frame_number = static_cast<std::uint8_t>(r.get(8));
  if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "payload truncated in the header");
  if (h.version != kCodecVersion)
    return rule_error(ErrorCode::unsupported, 2, "payload version " + std::to_string(h.version) + " is not 1");
  if (h.profile > kMaxPointProfile)
    return rule_error(ErrorCode::unsupported, 3, "payload profile " + std::to_string(h.profile) + " is not supported (0, 1)");
  if (type > kHeaderTypePredicted)
    return rule_error(ErrorCode::malformed_packet, 4, "reserved frame type " + std::to_string(type));
  if (reserved) return rule_error(ErrorCode::malformed_packet, 5, "reserved header bit is set");
  h.type = static_cast<FrameType>(type);
  if (h.type == FrameType::key && !h.mask_present)
    return rule_error(ErrorCode::malformed_packet, 5, "key frame without its validity mask");
  if (h.type == FrameType::key) r.get(32 + 8);  // timestamp, quantization step
  if (h.mask_present) h.mask = r.get64(mask_bits(static_cast<Profile>(h.profile)));
  if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "payload truncated in the header");
  return h;
}

// ---------------------------------------------------------------------------------------

Result<FrameEncoder> FrameEncoder::create(const CodecSettings& settings) {
  if (auto v = validate(settings); !v) return v.error();
  FrameEncoder e(settings);
  e.state_.quant_step_64 = static_cast<unsigned>(std::lround(settings.quant_step_px * 64.0));
  return e;
}

// Long on purpose: the bitstream in the order docs/protocol.md section 4 writes it;
// FrameDecoder::decode mirrors it line for line.
Result<EncodedFrame> FrameEncoder::encode(const Frame& frame) {
  if (auto v = validate(frame.points); !v) return v.error();
  const auto interval_ticks = static_cast<std::uint32_t>(settings_.key_interval_s * kRtpClockHz);
  const bool key = key_requested_ || !state_.synced ||
                   static_cast<std::uint32_t>(frame.timestamp - last_key_timestamp_) >= interval_ticks;
  // A new quantization step (set_quant_step) starts with a key frame, which carries it.
  const unsigned step_64 = key ? pending_step_64_.value_or(state_.quant_step_64) : state_.quant_step_64;
  const double q = step_64 / 64.0;
  const double limit = settings_.limits.max_abs_coordinate_px;
  std::array<std::int32_t, 2 * kMaxPointCount> values{};
  const Profile profile = settings_.profile;
  const std::uint64_t mask = frame.points.valid_mask & profile_mask(profile);
  for (std::size_t i = 0; i < kMaxPointCount; ++i) {
    if (!((mask >> i) & 1u)) continue;
    const Vec2 p = frame.points.position[i];
    if (std::abs(p.x) > limit || std::abs(p.y) > limit)
      return make_error(ErrorCode::invalid_argument,
                        "codec: point " + std::string(all_points_table()[i].name) +
                            " outside the coordinate limit");
    values[2 * i] = quantize(p.x / q);
    values[2 * i + 1] = quantize(p.y / q);
  }

  CodecState next = state_;
  next.quant_step_64 = step_64;
  next.frame_number = static_cast<std::uint8_t>(state_.synced ? state_.frame_number + 1 : 0);
  BitWriter w;
  w.put(kCodecVersion, 2);
  w.put(static_cast<unsigned>(profile), 2);
  next.profile = profile;
  if (key) {
    w.put(kHeaderTypeKey, 2);
    w.put_bit(true);   // mask present
    w.put_bit(false);  // reserved
    w.put(next.frame_number, 8);
    w.put(frame.timestamp, 32);
    w.put(next.quant_step_64, 8);
    w.put64(mask, mask_bits(profile));
    if (mask) {
      std::int32_t min_x = INT32_MAX, min_y = INT32_MAX, max_x = INT32_MIN, max_y = INT32_MIN;
      for (std::size_t i = 0; i < kMaxPointCount; ++i) {
        if (!((mask >> i) & 1u)) continue;
        min_x = std::min(min_x, values[2 * i]); max_x = std::max(max_x, values[2 * i]);
        min_y = std::min(min_y, values[2 * i + 1]); max_y = std::max(max_y, values[2 * i + 1]);
      }
      const unsigned wx = bits_for(static_cast<std::uint32_t>(max_x - min_x));
      const unsigned wy = bits_for(static_cast<std::uint32_t>(max_y - min_y));
      w.put(static_cast<std::uint32_t>(min_x) & 0xFFFFFFu, kOriginBits);
      w.put(static_cast<std::uint32_t>(min_y) & 0xFFFFFFu, kOriginBits);
      w.put(wx, 5);
      w.put(wy, 5);
      for (std::size_t i = 0; i < kMaxPointCount; ++i) {
        if (!((mask >> i) & 1u)) continue;
        w.put(static_cast<std::uint32_t>(values[2 * i] - min_x), wx);
        w.put(static_cast<std::uint32_t>(values[2 * i + 1] - min_y), wy);
      }
    }
    reset_for_key(next);
    for (std::size_t k = 0; k < values.size(); ++k) {
      next.predictor[k].position_q8 = std::int64_t{values[k]} * 256;
      next.predictor[k].seen = (mask >> (k / 2)) & 1u;
    }
    next.value = values;
  } else {
    const bool mask_changed = mask != state_.mask;
    w.put(kHeaderTypePredicted, 2);
    w.put_bit(mask_changed);
    w.put_bit(false);
    w.put(next.frame_number, 8);
    if (mask_changed) w.put64(mask, mask_bits(profile));
    ArithmeticEncoder enc(w);
    EncodeSide side{enc};
    std::int64_t dd = static_cast<std::int32_t>(frame.timestamp - state_.timestamp) - state_.timestamp_delta;
    next.value = values;
    if (!code_predicted_body(side, next, mask, dd, next.value))
      return make_error(ErrorCode::invalid_argument, "codec: residual too large to code");
    enc.finish();
    next.timestamp_delta = static_cast<std::int32_t>(frame.timestamp - state_.timestamp);
    for (std::size_t k = 0; k < values.size(); ++k)
      if (!((mask >> (k / 2)) & 1u)) next.value[k] = 0;
  }
  next.synced = true;
  next.timestamp = frame.timestamp;
  next.mask = mask;

  EncodedFrame out;
  if (w.overflowed()) return make_error(ErrorCode::invalid_argument, "codec: frame exceeds the payload limit");
  out.bytes = w.take();
  if (out.bytes.size() > settings_.limits.max_payload_bytes)
    return make_error(ErrorCode::invalid_argument, "codec: frame exceeds the payload limit");
  out.type = key ? FrameType::key : FrameType::predicted;
  out.frame_number = next.frame_number;
  if (key) {
    last_key_timestamp_ = frame.timestamp;
    key_requested_ = false;
    pending_step_64_.reset();
  }
  state_ = next;
  return out;
}

Result<void> FrameEncoder::set_quant_step(double step_px) {
  CodecSettings s = settings_;
  s.quant_step_px = step_px;
  if (auto v = validate(s); !v) return v.error();
  pending_step_64_ = static_cast<unsigned>(std::lround(step_px * 64.0));
  return {};
}

// ---------------------------------------------------------------------------------------

// Long on purpose: the bitstream in the order docs/protocol.md section 4 reads it, mirroring
// FrameEncoder::encode.
Result<Frame> FrameDecoder::decode(std::span<const std::uint8_t> payload) {
  if (payload.size() > limits_.max_payload_bytes)
    return rule_error(ErrorCode::malformed_packet, 12,
                      "payload of " + std::to_string(payload.size()) + " bytes exceeds the limit");
  auto header = parse_payload_header(payload);
  if (!header) return header.error();
  if (header->profile != static_cast<unsigned>(profile_))
    return rule_error(ErrorCode::unsupported, 3,
                      "payload profile " + std::to_string(header->profile) + ", the session's is " +
                          std::to_string(static_cast<unsigned>(profile_)));
  const unsigned width = mask_bits(profile_);
  BitReader r(payload);
  r.get(16);  // the fixed header fields, checked above
  CodecState next = state_;
  std::size_t end_bit = 0;

  if (header->type == FrameType::key) {
    next.timestamp = r.get(32);
    next.quant_step_64 = r.get(8);
    next.mask = r.get64(width);
    next.profile = profile_;
    if (next.quant_step_64 == 0)
      return rule_error(ErrorCode::malformed_packet, 6, "quantization step is zero");
    std::array<std::int32_t, 2 * kMaxPointCount> values{};
    if (next.mask) {
      auto sign_extend = [](std::uint32_t v) {
        return static_cast<std::int32_t>(v << 8) >> 8;  // 24-bit two's complement
      };
      const std::int32_t ox = sign_extend(r.get(kOriginBits));
      const std::int32_t oy = sign_extend(r.get(kOriginBits));
      const unsigned wx = r.get(5), wy = r.get(5);
      if (wx > kMaxWidthBits || wy > kMaxWidthBits)
        return rule_error(ErrorCode::malformed_packet, 8, "coordinate width over 24 bits");
      for (std::size_t i = 0; i < kMaxPointCount; ++i) {
        if (!((next.mask >> i) & 1u)) continue;
        values[2 * i] = ox + static_cast<std::int32_t>(r.get(wx));
        values[2 * i + 1] = oy + static_cast<std::int32_t>(r.get(wy));
      }
    }
    if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "key frame truncated");
    reset_for_key(next);
    for (std::size_t k = 0; k < values.size(); ++k) {
      next.predictor[k].position_q8 = std::int64_t{values[k]} * 256;
      next.predictor[k].seen = (next.mask >> (k / 2)) & 1u;
    }
    next.value = values;
    end_bit = r.bit_position();
  } else {
    if (!state_.synced)
      return rule_error(ErrorCode::missing_reference, 9,
                        "predicted frame " + std::to_string(header->frame_number) +
                            " but no key frame decoded since the last loss");
    if (header->frame_number != static_cast<std::uint8_t>(state_.frame_number + 1))
      return rule_error(ErrorCode::missing_reference, 9,
                        "predicted frame " + std::to_string(header->frame_number) +
                            " refers to frame " + std::to_string((header->frame_number + 255) % 256) +
                            ", decoder holds frame " + std::to_string(state_.frame_number));
    if (header->mask_present) {
      r.get64(width);
      next.mask = header->mask;
    }
    if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "predicted frame truncated");
    ArithmeticDecoder dec(r);
    DecodeSide side{dec};
    std::int64_t dd = 0;
    std::array<std::int32_t, 2 * kMaxPointCount> values{};
    if (!code_predicted_body(side, next, next.mask, dd, values))
      return rule_error(ErrorCode::malformed_packet, 10, "escape code longer than 32 bits");
    next.timestamp_delta = static_cast<std::int32_t>(static_cast<std::uint32_t>(state_.timestamp_delta + dd));
    next.timestamp = static_cast<std::uint32_t>(state_.timestamp + static_cast<std::uint32_t>(next.timestamp_delta));
    next.value = values;
    end_bit = dec.end_bit_position();
    if (end_bit > r.size_bits()) return rule_error(ErrorCode::malformed_packet, 1, "predicted frame truncated");
    if (!dec.termination_matches())
      return rule_error(ErrorCode::malformed_packet, 11, "arithmetic coder termination bits do not match");
  }

  // [R11] the payload ends in the byte holding the last coded bit, padded with zeros.
  if ((end_bit + 7) / 8 != payload.size())
    return rule_error(ErrorCode::malformed_packet, 11,
                      "payload has " + std::to_string(payload.size()) + " bytes, the frame codes " +
                          std::to_string((end_bit + 7) / 8));
  if (end_bit % 8) {
    const unsigned pad_bits = 8 - end_bit % 8;
    if (payload.back() & ((1u << pad_bits) - 1u))
      return rule_error(ErrorCode::malformed_packet, 11, "padding bits are not zero");
  }
  // [R7] every reconstructed coordinate inside the limit.
  const double q = next.quant_step_64 / 64.0;
  for (std::size_t k = 0; k < next.value.size(); ++k) {
    if (!((next.mask >> (k / 2)) & 1u)) continue;
    if (std::abs(next.value[k] * q) > limits_.max_abs_coordinate_px)
      return rule_error(ErrorCode::malformed_packet, 7,
                        "point " + std::string(all_points_table()[k / 2].name) + " outside the coordinate limit");
  }
  next.frame_number = header->frame_number;
  next.synced = true;
  state_ = next;
  return state_.frame();
}

}  // namespace mbasic::protocol
