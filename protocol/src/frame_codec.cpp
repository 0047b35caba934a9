// The parameter codec (docs/protocol.md section 4): the frame encoder and decoder and the state
// they share. One file on purpose: the encoder's and the decoder's halves must stay mirror
// images bit for bit (each context, each rule), and reading them side by side is how a change to
// one is checked against the other; the sections below are the shared state, the header, the
// encoder, the decoder.
#include "mbasic/protocol/frame_codec.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <string>
#include <type_traits>

namespace mbasic::protocol {
namespace {

// 128-bit intermediates for the exact integer fits (GCC and Clang, also under Emscripten).
__extension__ using Int128 = __int128;

using detail::CodecState;
using detail::PointPredictor;
using detail::SignedContexts;

constexpr unsigned kHeaderTypeKey = 0, kHeaderTypePredicted = 1;
// Version 2's frame number has 2 bits: it catches a gap of up to 3 frames in a stream the
// transport did not number (a file, a fuzzer); RTP's sequence numbers catch the rest
// (FrameDecoder::note_loss). Version 1's has 8.
unsigned frame_number_modulus(unsigned version) { return version >= 2 ? 4u : 256u; }
constexpr unsigned kKeyShiftBits = 4;  // version 2 key frame: the residuals' raw low bits
constexpr unsigned kMaxKeyShift = 12;
// Version 2 key frames predict each point from a frontal neutral face placed by the first two
// points coded (a similarity): the default head's 39 points seen from the front, eye_r_outer
// at the origin, eye_l_outer at (1024, 0), mirror-symmetric (docs/protocol.md, "Key frames").
constexpr std::array<std::array<std::int32_t, 2>, kMaxPointCount> kKeyTemplate = {
    {{-25, -137}, {1049, -137}, {176, -176}, {848, -176}, {332, -117}, {692, -117}, {0, 0},     {1024, 0},  {276, 19},
     {748, 19},   {134, -50},   {890, -50},  {135, 47},   {889, 47},   {397, 512},  {627, 512}, {242, 835}, {782, 835},
     {428, 746},  {596, 746},   {429, 953},  {595, 953},  {512, 1308}, {274, 822},  {340, 791}, {408, 757}, {477, 748},
     {547, 748},  {616, 757},   {684, 791},  {750, 822},  {274, 858},  {341, 901},  {409, 942}, {478, 954}, {546, 954},
     {615, 942},  {683, 901},   {750, 858},  {138, 10},   {886, 10}}};
// The mask has one bit per point of the profile (23, 25, 39 or 41), in the profile's order
// (feature_points.hpp, profile_point): the irises follow the chin when the lip contour is not
// there. Profiles 0 and 1 number the mask as the ids.
unsigned mask_bits(Profile p) { return static_cast<unsigned>(point_count(p)); }
constexpr std::uint64_t kPaperMask = (std::uint64_t{1} << kFeaturePointCount) - 1u;
std::uint64_t wire_mask(std::uint64_t id_mask, Profile p) {
  if (has_lip_contour(p)) return id_mask;
  return (id_mask & kPaperMask) | (((id_mask >> kShapePointCount) & 3u) << kFeaturePointCount);
}
std::uint64_t id_mask(std::uint64_t wire, Profile p) {
  if (has_lip_contour(p)) return wire;
  return (wire & kPaperMask) | (((wire >> kFeaturePointCount) & 3u) << kShapePointCount);
}
constexpr unsigned kOriginBits = 24;  // signed, two's complement
constexpr unsigned kMaxWidthBits = 24;
constexpr unsigned kMaxEscapePrefix = 32;
// Alpha-beta predictor gains in 1/256 (docs/protocol.md, "Prediction").
// Per context class (rigid, brows, lids, mouth, chin, lip contour): the rigid points and brows
// move with the head, smoothly, so they get slow gains that average the jitter away; lids and
// mouth move fast (blinks, speech) and get fast ones.
// The irises jump (saccades) and rest (fixations): the lids' fast gains.
constexpr std::array<std::int64_t, detail::kContextClasses> kAlpha = {80, 80, 160, 160, 160, 160, 160};
constexpr std::array<std::int64_t, detail::kContextClasses> kBeta = {10, 10, 48, 48, 48, 48, 48};
// The other point of a left/right pair; the chin's partner is the right lower lip; a contour
// place's, its mirror on the same lip; an iris's, the other iris.
constexpr std::array<std::uint8_t, kMaxPointCount> kPartner = {1,  0,  3,  2,  5,  4,  7,  6,  9,  8,  11, 10, 13, 12,
                                                               15, 14, 17, 16, 19, 18, 21, 20, 20, 30, 29, 28, 27, 26,
                                                               25, 24, 23, 38, 37, 36, 35, 34, 33, 32, 31, 40, 39};

Error rule_error(ErrorCode code, int rule, const std::string& what) {
  return make_error(code, "[R" + std::to_string(rule) + "] " + what, rule);
}

// Coding order: the rigid points first, so their common motion can steer the rest; the lip
// contour, then the irises, last (a profile's order is the whole order without the points it lacks).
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
// 4 chin, 5 lip contour, 6 irises (the grouping of common/feature_points.hpp, written out for
// the hot loop).
constexpr std::array<std::uint8_t, kMaxPointCount> kContextClass = {1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 2, 2, 2, 2,
                                                                    0, 0, 3, 3, 3, 3, 3, 3, 4, 5, 5, 5, 5, 5,
                                                                    5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 6, 6};
// The classes and points a profile without the eyes holds: the state's hash covers only
// these there, so the hashes of profiles 0 and 1 are what they were before the eyes.
constexpr std::size_t kClassesWithoutEyes = 6;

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
  unsigned symbol(unsigned s, SymbolContext& ctx) {
    coder.encode_symbol(s, ctx);
    return s;
  }
  unsigned bypass(unsigned b) {
    coder.encode_bypass(b);
    return b;
  }
  unsigned bit(unsigned b, BitContext& ctx) {
    coder.encode(b, ctx);
    return b;
  }
};
struct DecodeSide {
  ArithmeticDecoder& coder;
  unsigned symbol(unsigned, SymbolContext& ctx) { return coder.decode_symbol(ctx); }
  unsigned bypass(unsigned) { return coder.decode_bypass(); }
  unsigned bit(unsigned, BitContext& ctx) { return coder.decode(ctx); }
};

// Signed integer: one symbol of 16 on an adaptive distribution, ordered 0, +1, -1, ..., +7,
// -7, then the escape: a sign and an order-0 Exp-Golomb code of |v| - 8 on bypass bits.
// Returns false on an escape prefix longer than kMaxEscapePrefix (32).
constexpr unsigned kEscapeSymbol = SymbolContext::kSymbols - 1;
constexpr std::int64_t kEscapeBase = kEscapeSymbol / 2 + 1;  // 8: the smallest escaped magnitude

template <typename Side>
[[gnu::always_inline]] inline bool code_signed(Side& side, SignedContexts& ctx, std::int64_t& v) {
  constexpr bool encoding = std::is_same_v<Side, EncodeSide>;
  // What the encoder codes; the decoder's v is a placeholder it never reads.
  unsigned symbol_enc = 0;
  std::uint64_t magnitude_enc = 0;
  if constexpr (encoding) {
    magnitude_enc = v < 0 ? static_cast<std::uint64_t>(-v) : static_cast<std::uint64_t>(v);
    symbol_enc = magnitude_enc >= static_cast<std::uint64_t>(kEscapeBase) ? kEscapeSymbol
                 : v > 0                                                  ? static_cast<unsigned>(2 * v - 1)
                                                                          : static_cast<unsigned>(-2 * v);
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

// -log2(width / 2^total_bits) in bits, from a 32-entry table of the mantissa: the encoder's
// cost estimates need a few percent, not libm (a frame weighs ~150 candidates).
double cost_bits(std::uint32_t width, unsigned total_bits) {
  static const std::array<double, 33> kLog2 = [] {
    std::array<double, 33> t{};
    for (unsigned i = 0; i <= 32; ++i) t[i] = std::log2(1.0 + i / 32.0);
    return t;
  }();
  if (width == 0) return 64;
  const unsigned e = static_cast<unsigned>(std::bit_width(width)) - 1;
  const unsigned frac = e >= 5 ? (width >> (e - 5)) & 31u : (width << (5 - e)) & 31u;
  return total_bits - (e + kLog2[frac]);
}

// The encoder's estimate of what coding v in ctx costs, in bits (the context's current
// probabilities; an escape adds its bypass bits). Used only to choose among residuals.
double signed_cost_bits(const SignedContexts& ctx, std::int64_t v) {
  const std::uint64_t mag = v < 0 ? static_cast<std::uint64_t>(-v) : static_cast<std::uint64_t>(v);
  const unsigned symbol = mag >= static_cast<std::uint64_t>(kEscapeBase) ? kEscapeSymbol
                          : v > 0                                        ? static_cast<unsigned>(2 * v - 1)
                                                                         : static_cast<unsigned>(-2 * v);
  double bits = cost_bits(ctx.symbol.bound(symbol + 1) - ctx.symbol.bound(symbol), 15);
  if (symbol == kEscapeSymbol) bits += 2.0 * std::bit_width(mag - static_cast<std::uint64_t>(kEscapeBase) + 1);
  return bits;
}
double bit_cost_bits(const BitContext& ctx, unsigned bit) { return cost_bits(bit ? 4096u - ctx.p0 : ctx.p0, 12); }

// What the encoder aims at, for its choice of residuals: the unquantized coordinates in
// quanta and the weight of a bit against a squared quantum (0: plain rounding).
struct RdTarget {
  const std::array<double, 2 * kMaxPointCount>* value = nullptr;
  double lambda = 0;
};

// The residual, of the rounded one, one step toward zero and zero, that minimizes squared
// error (steps) plus lambda times its estimated bits: small moves the prediction already
// nearly makes cost nothing, so the decoder's predictor carries them (the encoder's only
// freedom: the decoder reads whatever residual comes).
constexpr std::int64_t kRdZeroReach = 3;  // zero is tried for residuals up to this many steps
std::int64_t choose_residual(const SignedContexts& ctx, double exact, std::int64_t rounded, double lambda,
                             double& cost) {
  std::int64_t best = rounded;
  double best_j = (exact - rounded) * (exact - rounded) + lambda * signed_cost_bits(ctx, rounded);
  if (rounded == 0) {
    cost = best_j;
    return best;
  }
  // One step toward the prediction, and the prediction itself when it is near: a bit is
  // worth lambda squared steps, so only near moves can pay.
  const std::int64_t toward = rounded > 0 ? rounded - 1 : rounded + 1;
  const double j1 = (exact - toward) * (exact - toward) + lambda * signed_cost_bits(ctx, toward);
  if (j1 < best_j) best_j = j1, best = toward;
  if (toward != 0 && std::abs(rounded) <= kRdZeroReach) {
    const double j0 = exact * exact + lambda * signed_cost_bits(ctx, 0);
    if (j0 < best_j) best_j = j0, best = 0;
  }
  cost = best_j;
  return best;
}

// Division rounding half away from zero (den > 0), clamped to +-2^48: both sides compute the
// same integer, and hostile residuals cannot overflow what follows.
std::int64_t div_round(Int128 num, Int128 den) {
  const Int128 q = (num >= 0 ? num + den / 2 : num - den / 2) / den;
  constexpr Int128 kLimit = Int128{1} << 48;
  return static_cast<std::int64_t>(std::clamp(q, -kLimit, kLimit));
}

// Version 2's model of the head's rigid motion within a frame: a 2D similarity (rotation and
// scale about the centroid; the translation is the shrunk mean innovation the caller adds)
// fitted by least squares to the innovations of the rigid points (coded first), at their
// predicted positions, and applied to every later point. Integer, so both sides agree: the
// sums are n-scaled, and the fit is frozen once, in 1/65536, when the first non-rigid point
// comes, so the per-point evaluation is two multiplies.
struct MotionFit {
  // Positions clamped to 2^24 quanta (a real one is under 2^21) and innovations by the caller
  // to 2^36 q8: every product below then stays under 2^110.
  static constexpr std::int64_t kPositionClamp = std::int64_t{1} << 24;
  static constexpr std::int64_t kMinPoints = 3;                      // two fix a similarity; one more to trust it
  static constexpr std::int64_t kPrior = 3;                          // the fit is shrunk by n / (n + kPrior)
  static constexpr std::int64_t kGainClamp = std::int64_t{1} << 30;  // q8 per quantum, in 1/65536
  std::int64_t n = 0;
  std::array<Int128, 2> p{0, 0}, e{0, 0};  // sums of positions (quanta), innovations (q8)
  Int128 pp = 0, pe_dot = 0, pe_cross = 0;
  bool frozen = false;
  std::int64_t cx = 0, cy = 0, a_q16 = 0, b_q16 = 0;
  void add(std::int64_t px, std::int64_t py, std::int64_t ex, std::int64_t ey) {
    px = std::clamp(px, -kPositionClamp, kPositionClamp), py = std::clamp(py, -kPositionClamp, kPositionClamp);
    ++n;
    p[0] += px, p[1] += py, e[0] += ex, e[1] += ey;
    pp += Int128{px} * px + Int128{py} * py;
    pe_dot += Int128{px} * ex + Int128{py} * ey;
    pe_cross += Int128{px} * ey - Int128{py} * ex;
  }
  void freeze() {
    frozen = true;
    if (n < kMinPoints) return;
    const Int128 spread = n * pp - (p[0] * p[0] + p[1] * p[1]);  // n^2 var
    if (spread <= 0) return;
    const Int128 a = n * pe_dot - (p[0] * e[0] + p[1] * e[1]);    // n^2 cov, dot
    const Int128 b = n * pe_cross - (p[0] * e[1] - p[1] * e[0]);  // n^2 cov, cross
    const Int128 den = spread * (n + kPrior);
    a_q16 = std::clamp(div_round(a * 65536 * n, den), -kGainClamp, kGainClamp);
    b_q16 = std::clamp(div_round(b * 65536 * n, den), -kGainClamp, kGainClamp);
    cx = div_round(p[0], n), cy = div_round(p[1], n);
  }
  // The rotation-and-scale part of the motion at (px, py), in q8 (zero before the freeze).
  std::array<std::int64_t, 2> at(std::int64_t px, std::int64_t py) const {
    if (!frozen) return {0, 0};
    const std::int64_t dx = std::clamp(px, -kPositionClamp, kPositionClamp) - cx;
    const std::int64_t dy = std::clamp(py, -kPositionClamp, kPositionClamp) - cy;
    return {(a_q16 * dx - b_q16 * dy) >> 16, (a_q16 * dy + b_q16 * dx) >> 16};
  }
};

void reset_for_key(CodecState& s) {
  s.predictor = {};
  s.residual_ctx = {};
  s.fresh_ctx = {};
  s.timestamp_ctx = {};
  s.still_ctx = {};
  s.timestamp_delta = 0;
}

// The template's point j placed by the similarity that maps the template's points first and
// second onto a and b: A + (B - A) (T_j - T_first) conj(D) / |D|^2, D = T_second - T_first
// (complex numbers; the template's points are distinct, so |D| > 0).
std::array<std::int64_t, 2> template_prediction(std::uint8_t first, std::uint8_t second,
                                                const std::array<std::int64_t, 2>& a,
                                                const std::array<std::int64_t, 2>& b, std::uint8_t j) {
  const auto& t0 = kKeyTemplate[first];
  const std::int64_t dx = kKeyTemplate[second][0] - t0[0], dy = kKeyTemplate[second][1] - t0[1];
  const std::int64_t wx0 = kKeyTemplate[j][0] - t0[0], wy0 = kKeyTemplate[j][1] - t0[1];
  const std::int64_t wx = wx0 * dx + wy0 * dy, wy = wy0 * dx - wx0 * dy;
  const Int128 ex = b[0] - a[0], ey = b[1] - a[1];
  const Int128 den = dx * dx + dy * dy;
  return {a[0] + div_round(ex * wx - ey * wy, den), a[1] + div_round(ex * wy + ey * wx, den)};
}

// Version 2 key frame body, after the mask and the shift: every point in coding order,
// predicted from a neutral frontal face (kKeyTemplate) placed by the similarity that maps the
// template's first two coded points onto the frame's (the first point predicts from 0, the
// second from the first); each residual's high part (residual >> shift, floor) on the
// adaptive coder and its `shift` low bits raw. The contexts are the frame's own (reset after).
template <typename Side>
bool code_key_body(Side& side, CodecState& s, std::uint64_t mask, unsigned shift,
                   std::array<std::int32_t, 2 * kMaxPointCount>& values) {
  std::size_t n = 0;
  std::uint8_t first = 0, second = 0;
  std::array<std::int64_t, 2> a{}, b{};
  for (std::uint8_t point : kCodingOrder) {
    if (!((mask >> point) & 1u)) continue;
    std::array<std::int64_t, 2> pred{0, 0};
    if (n == 1) pred = a;
    if (n >= 2) pred = template_prediction(first, second, a, b, point);
    const std::size_t cls = kContextClass[point];
    for (int axis = 0; axis < 2; ++axis) {
      const std::size_t k = 2 * point + axis;
      SignedContexts& ctx = n < 2 ? s.fresh_ctx : s.residual_ctx[2 * cls + axis];
      const std::int64_t residual = std::int64_t{values[k]} - pred[axis];
      std::int64_t high = residual >> shift;  // arithmetic shift: floor
      std::uint64_t low = static_cast<std::uint64_t>(residual - high * (std::int64_t{1} << shift));
      if (!code_signed(side, ctx, high)) return false;
      std::uint64_t got = 0;
      for (unsigned i = shift; i-- > 0;) got = (got << 1) | side.bypass((low >> i) & 1u);
      const std::int64_t v = pred[axis] + high * (std::int64_t{1} << shift) + static_cast<std::int64_t>(got);
      values[k] = static_cast<std::int32_t>(std::clamp<std::int64_t>(v, INT32_MIN, INT32_MAX));
    }
    if (n == 0) first = point, a = {values[2 * point], values[2 * point + 1]};
    if (n == 1) second = point, b = {values[2 * point], values[2 * point + 1]};
    ++n;
  }
  return true;
}

// The body of a predicted frame, shared by both sides. `values` holds the new frame's
// quantized coordinates on the encoder side and receives them on the decoder side.
// new_mask: the mask of the new frame. Returns false on a malformed escape code.
// Version 1 predicts each point by its alpha-beta predictor plus the frame's common
// translation (the shrunk mean innovation so far, averaged with the mirror partner's);
// version 2 adds the similarity fitted to the innovations so far, takes the partner's own
// motion (its innovation less the common motion), and codes a "did not move" flag first.
template <typename Side>
bool code_predicted_body(Side& side, CodecState& s, std::uint64_t new_mask, std::int64_t& timestamp_dd,
                         std::array<std::int32_t, 2 * kMaxPointCount>& values, RdTarget rd = {}) {
  constexpr bool encoding = std::is_same_v<Side, EncodeSide>;
  const bool v2 = s.version >= 2;
  if (!code_signed(side, s.timestamp_ctx, timestamp_dd)) return false;
  // Points that left the mask lose their velocity: when they come back, hold position.
  for (std::size_t i = 0; i < kMaxPointCount; ++i)
    if (!((new_mask >> i) & 1u))
      for (int a = 0; a < 2; ++a) s.predictor[2 * i + a].velocity_q8 = 0;

  std::array<std::int64_t, 2> innovation_sum{0, 0};
  std::array<std::int64_t, 2> coded_sum{0, 0};
  std::int64_t coded_count = 0;
  MotionFit fit;
  // Per point coded so far in this frame (x, y): version 1 its innovation, version 2 its own
  // motion (innovation less the common motion predicted for it): the partner's share.
  std::array<std::int64_t, 2 * kMaxPointCount> innovation{};
  std::uint64_t coded_mask = 0;
  constexpr std::int64_t kFitClamp = std::int64_t{1} << 36;  // q8: far past any real motion
  for (std::uint8_t point : kCodingOrder) {
    if (!((new_mask >> point) & 1u)) continue;
    const std::size_t cls = kContextClass[point];
    const std::size_t kx = 2 * point;
    if (v2 && cls != 0 && !fit.frozen) fit.freeze();
    if (s.predictor[kx].seen) {
      std::array<std::int64_t, 2> pred_q8{}, common_q8{}, pred{}, residual{};
      const std::array<std::int64_t, 2> sim =
          v2 ? fit.at(round_q8(s.predictor[kx].position_q8 + s.predictor[kx].velocity_q8),
                      round_q8(s.predictor[kx + 1].position_q8 + s.predictor[kx + 1].velocity_q8))
             : std::array<std::int64_t, 2>{0, 0};
      const std::uint8_t partner = kPartner[point];
      const bool partner_coded = (coded_mask >> partner) & 1u;
      for (int a = 0; a < 2; ++a) {
        const PointPredictor& p = s.predictor[kx + a];
        pred_q8[a] = p.position_q8 + p.velocity_q8;
        // Common motion: the shrunk mean innovation of the points already coded in this frame
        // (version 2: plus the fitted rotation and scale), then the partner's share.
        common_q8[a] = ((innovation_sum[a] * kShrinkReciprocal[coded_count]) >> 16) + sim[a];
        std::int64_t offset_q8 = common_q8[a];
        if (partner_coded)
          offset_q8 = v2 ? offset_q8 + innovation[2 * partner + a] / 2 : (offset_q8 + innovation[2 * partner + a]) / 2;
        pred[a] = round_q8(pred_q8[a] + offset_q8);
        residual[a] = std::int64_t{values[kx + a]} - pred[a];
      }
      if constexpr (encoding) {
        if (rd.value && rd.lambda > 0) {
          std::array<double, 2> cost{};
          for (int a = 0; a < 2; ++a)
            residual[a] = choose_residual(s.residual_ctx[2 * cls + a], (*rd.value)[kx + a] - pred[a], residual[a],
                                          rd.lambda, cost[a]);
          if (v2 && (residual[0] || residual[1])) {
            const double ex = (*rd.value)[kx] - pred[0], ey = (*rd.value)[kx + 1] - pred[1];
            const double still = ex * ex + ey * ey + rd.lambda * bit_cost_bits(s.still_ctx[cls], 1);
            if (still < cost[0] + cost[1] + rd.lambda * bit_cost_bits(s.still_ctx[cls], 0)) residual = {0, 0};
          }
        }
      }
      bool still = false;
      if (v2) still = side.bit(residual[0] == 0 && residual[1] == 0, s.still_ctx[cls]);
      std::array<std::int64_t, 2> e{};
      for (int a = 0; a < 2; ++a) {
        if (still) residual[a] = 0;
        else if (!code_signed(side, s.residual_ctx[2 * cls + a], residual[a])) return false;
        PointPredictor& p = s.predictor[kx + a];
        const std::int64_t v = pred[a] + residual[a];
        e[a] = v * 256 - pred_q8[a];
        p.position_q8 = pred_q8[a] + ((kAlpha[cls] * e[a]) >> 8);
        p.velocity_q8 += (kBeta[cls] * e[a]) >> 8;
        innovation_sum[a] += e[a];
        innovation[kx + a] = v2 ? std::clamp(e[a] - common_q8[a], -kFitClamp, kFitClamp) : e[a];
        values[kx + a] = static_cast<std::int32_t>(std::clamp<std::int64_t>(v, INT32_MIN, INT32_MAX));
        coded_sum[a] += v;
      }
      if (v2 && !fit.frozen)
        fit.add(round_q8(pred_q8[0]), round_q8(pred_q8[1]), std::clamp(e[0], -kFitClamp, kFitClamp),
                std::clamp(e[1], -kFitClamp, kFitClamp));
    } else {
      for (int a = 0; a < 2; ++a) {
        // First sight since the key frame: predict the mean of what this frame coded so far.
        PointPredictor& p = s.predictor[kx + a];
        const std::int64_t pred = coded_count ? coded_sum[a] / coded_count : 0;
        std::int64_t residual = std::int64_t{values[kx + a]} - pred;
        if (!code_signed(side, s.fresh_ctx, residual)) return false;
        const std::int64_t v = pred + residual;
        p.position_q8 = v * 256;
        p.velocity_q8 = 0;
        p.seen = true;
        values[kx + a] = static_cast<std::int32_t>(std::clamp<std::int64_t>(v, INT32_MIN, INT32_MAX));
        coded_sum[a] += v;
      }
    }
    coded_mask |= std::uint64_t{1} << point;
    ++coded_count;
  }
  return true;
}

unsigned bits_for(std::uint32_t span) { return span ? static_cast<unsigned>(std::bit_width(span)) : 0; }

// The shift whose raw bits hold about half of a typical template residual: the mean
// absolute residual of the points after the first two, its bit width less 2.
unsigned key_shift_guess(std::uint64_t mask, const std::array<std::int32_t, 2 * kMaxPointCount>& values) {
  std::int64_t sum = 0, count = 0;
  std::size_t n = 0;
  std::array<std::int64_t, 2> a{}, b{};
  std::uint8_t first = 0, second = 0;
  for (std::uint8_t point : kCodingOrder) {
    if (!((mask >> point) & 1u)) continue;
    if (n >= 2) {
      const auto pred = template_prediction(first, second, a, b, point);
      for (int axis = 0; axis < 2; ++axis)
        sum += std::abs(std::int64_t{values[2 * point + axis]} - pred[axis]), ++count;
    }
    if (n == 0) first = point, a = {values[2 * point], values[2 * point + 1]};
    if (n == 1) second = point, b = {values[2 * point], values[2 * point + 1]};
    ++n;
  }
  if (!count) return 0;
  const unsigned width = static_cast<unsigned>(std::bit_width(static_cast<std::uint64_t>(sum / count)));
  return std::min(width > 2 ? width - 2 : 0u, kMaxKeyShift);
}

}  // namespace

// ---------------------------------------------------------------------------------------

Result<void> validate(const CodecSettings& s) {
  if (s.version < kMinCodecVersion || s.version > kCodecVersion)
    return make_error(ErrorCode::invalid_argument, "codec: bitstream version must be 1 or 2");
  if (!std::isfinite(s.rd_lambda) || s.rd_lambda < 0 || s.rd_lambda > 100)
    return make_error(ErrorCode::invalid_argument,
                      "codec: the rate-distortion weight must be in [0, 100] squared steps a bit");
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
  mix(version, 1);
  mix(static_cast<std::uint64_t>(profile), 1);
  mix(frame_number, 1);
  mix(timestamp, 4);
  mix(static_cast<std::uint64_t>(timestamp_delta), 8);
  mix(quant_step_64, 1);
  mix(mask, 8);
  const bool eyes = has_eyes(profile);
  const std::size_t coords = 2 * (eyes ? kMaxPointCount : kShapePointCount);
  const std::size_t classes = eyes ? kContextClasses : kClassesWithoutEyes;
  for (std::size_t k = 0; k < coords; ++k) mix(static_cast<std::uint32_t>(value[k]), 4);
  for (std::size_t k = 0; k < coords; ++k) {
    const auto& p = predictor[k];
    mix(static_cast<std::uint64_t>(p.position_q8), 8);
    mix(static_cast<std::uint64_t>(p.velocity_q8), 8);
    mix(p.seen, 1);
  }
  auto mix_ctx = [&](const SignedContexts& c) {
    for (auto f : c.symbol.cdf) mix(static_cast<std::uint32_t>(f), 2);
    mix(c.symbol.count, 1);
  };
  for (std::size_t c = 0; c < 2 * classes; ++c) mix_ctx(residual_ctx[c]);
  mix_ctx(fresh_ctx);
  mix_ctx(timestamp_ctx);
  for (std::size_t c = 0; c < classes; ++c) mix(still_ctx[c].p0, 2);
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

namespace {
// The header of the frame at the reader's position; fixed_bits is relative to it.
Result<PayloadHeader> parse_header(BitReader& r) {
  const std::size_t start = r.bit_position();
  PayloadHeader h;
  h.version = r.get(2);
  h.profile = r.get(2);
  if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "payload truncated in the header");
  if (h.version < kMinCodecVersion || h.version > kCodecVersion)
    return rule_error(ErrorCode::unsupported, 2, "payload version " + std::to_string(h.version) + " is not 1 or 2");
  unsigned type = 0;
  bool reserved = false;
  if (h.version == 1) {
    type = r.get(2);
    h.mask_present = r.get_bit();
    reserved = r.get_bit();
    h.frame_number = static_cast<std::uint8_t>(r.get(8));
  } else {
    type = r.get(1);
    h.mask_present = r.get_bit();
    h.frame_number = static_cast<std::uint8_t>(r.get(2));
  }
  h.fixed_bits = static_cast<unsigned>(r.bit_position() - start);
  if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "payload truncated in the header");
  if (h.profile > kMaxPointProfile)
    return rule_error(ErrorCode::unsupported, 3,
                      "payload profile " + std::to_string(h.profile) + " is not supported (0 to 3)");
  if (type > kHeaderTypePredicted)
    return rule_error(ErrorCode::malformed_packet, 4, "reserved frame type " + std::to_string(type));
  if (reserved) return rule_error(ErrorCode::malformed_packet, 5, "reserved header bit is set");
  h.type = static_cast<FrameType>(type);
  if (h.type == FrameType::key && !h.mask_present)
    return rule_error(ErrorCode::malformed_packet, 5, "key frame without its validity mask");
  if (h.type == FrameType::key) r.get(32), r.get(8);  // timestamp, quantization step
  if (h.mask_present)
    h.mask = id_mask(r.get64(mask_bits(static_cast<Profile>(h.profile))), static_cast<Profile>(h.profile));
  if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "payload truncated in the header");
  return h;
}
}  // namespace

Result<PayloadHeader> parse_payload_header(std::span<const std::uint8_t> payload) {
  BitReader r(payload);
  return parse_header(r);
}

Result<std::vector<std::uint8_t>> join_frames(std::span<const EncodedFrame> frames, const CodecLimits& limits) {
  if (frames.empty() || frames.size() > kMaxFramesPerPayload)
    return make_error(ErrorCode::invalid_argument,
                      "codec: a payload holds 1 to " + std::to_string(kMaxFramesPerPayload) + " frames");
  BitWriter w;
  for (const auto& f : frames) {
    std::size_t left = f.bits;
    for (std::size_t i = 0; left > 0; ++i) {
      const unsigned n = static_cast<unsigned>(std::min<std::size_t>(8, left));
      w.put(static_cast<std::uint32_t>(f.bytes[i] >> (8 - n)), n);
      left -= n;
    }
  }
  if (w.overflowed() || (w.bit_count() + 7) / 8 > limits.max_payload_bytes)
    return make_error(ErrorCode::invalid_argument, "codec: the frames exceed the payload limit together");
  return w.take();
}

// ---------------------------------------------------------------------------------------

Result<FrameEncoder> FrameEncoder::create(const CodecSettings& settings) {
  if (auto v = validate(settings); !v) return v.error();
  FrameEncoder e(settings);
  e.state_.quant_step_64 = static_cast<unsigned>(std::lround(settings.quant_step_px * 64.0));
  e.state_.version = settings.version;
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
  std::array<double, 2 * kMaxPointCount> exact{};
  const Profile profile = settings_.profile;
  const std::uint64_t mask = frame.points.valid_mask & profile_mask(profile);
  for (std::size_t i = 0; i < kMaxPointCount; ++i) {
    if (!((mask >> i) & 1u)) continue;
    const Vec2 p = frame.points.position[i];
    if (std::abs(p.x) > limit || std::abs(p.y) > limit)
      return make_error(ErrorCode::invalid_argument,
                        "codec: point " + std::string(all_points_table()[i].name) + " outside the coordinate limit");
    values[2 * i] = quantize(p.x / q);
    values[2 * i + 1] = quantize(p.y / q);
    exact[2 * i] = p.x / q;
    exact[2 * i + 1] = p.y / q;
  }

  CodecState next = state_;
  const unsigned version = settings_.version;
  next.version = version;
  next.quant_step_64 = step_64;
  next.frame_number =
      static_cast<std::uint8_t>(state_.synced ? (state_.frame_number + 1) % frame_number_modulus(version) : 0);
  BitWriter w;
  w.put(version, 2);
  w.put(static_cast<unsigned>(profile), 2);
  next.profile = profile;
  const auto put_fixed = [&](unsigned type, bool mask_present) {
    if (version == 1) {
      w.put(type, 2);
      w.put_bit(mask_present);
      w.put_bit(false);  // reserved
      w.put(next.frame_number, 8);
    } else {
      w.put(type, 1);
      w.put_bit(mask_present);
      w.put(next.frame_number, 2);
    }
  };
  if (key) {
    put_fixed(kHeaderTypeKey, true);
    w.put(frame.timestamp, 32);
    w.put(next.quant_step_64, 8);
    w.put64(wire_mask(mask, profile), mask_bits(profile));
    reset_for_key(next);
    if (mask && version == 1) {
      std::int32_t min_x = INT32_MAX, min_y = INT32_MAX, max_x = INT32_MIN, max_y = INT32_MIN;
      for (std::size_t i = 0; i < kMaxPointCount; ++i) {
        if (!((mask >> i) & 1u)) continue;
        min_x = std::min(min_x, values[2 * i]);
        max_x = std::max(max_x, values[2 * i]);
        min_y = std::min(min_y, values[2 * i + 1]);
        max_y = std::max(max_y, values[2 * i + 1]);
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
    } else if (mask) {
      // The shift that codes this frame shortest, of three around the one the residuals'
      // size suggests (a plain first pass: the template's prediction from the first two).
      std::optional<BitWriter> best;
      const unsigned guess = key_shift_guess(mask, values);
      for (unsigned shift = guess ? guess - 1 : 0; shift <= std::min(guess + 1, kMaxKeyShift); ++shift) {
        BitWriter t = w;
        t.put(shift, kKeyShiftBits);
        CodecState trial = next;
        auto v = values;
        ArithmeticEncoder enc(t);
        EncodeSide side{enc};
        if (!code_key_body(side, trial, mask, shift, v)) continue;
        enc.finish();
        if (!t.overflowed() && (!best || t.bit_count() < best->bit_count())) best = t;
      }
      if (!best) return make_error(ErrorCode::invalid_argument, "codec: key frame cannot be coded");
      w = *best;
    }
    reset_for_key(next);
    for (std::size_t k = 0; k < values.size(); ++k) {
      next.predictor[k].position_q8 = std::int64_t{values[k]} * 256;
      next.predictor[k].seen = (mask >> (k / 2)) & 1u;
    }
    next.value = values;
  } else {
    const bool mask_changed = mask != state_.mask;
    put_fixed(kHeaderTypePredicted, mask_changed);
    if (mask_changed) w.put64(wire_mask(mask, profile), mask_bits(profile));
    ArithmeticEncoder enc(w);
    EncodeSide side{enc};
    std::int64_t dd = static_cast<std::int32_t>(frame.timestamp - state_.timestamp) - state_.timestamp_delta;
    next.value = values;
    if (!code_predicted_body(side, next, mask, dd, next.value, RdTarget{&exact, settings_.rd_lambda}))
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
  out.bits = w.bit_count();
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
Result<CodecState> FrameDecoder::decode_one(std::span<const std::uint8_t> payload, std::size_t start,
                                            std::size_t& end_bit, FrameType& type) const {
  BitReader r(payload);
  r.seek(start);
  auto header = parse_header(r);
  if (!header) return header.error();
  type = header->type;
  if (header->profile != static_cast<unsigned>(profile_))
    return rule_error(ErrorCode::unsupported, 3,
                      "payload profile " + std::to_string(header->profile) + ", the session's is " +
                          std::to_string(static_cast<unsigned>(profile_)));
  const unsigned width = mask_bits(profile_);
  r.seek(start + header->fixed_bits);  // the fixed header fields, checked above
  CodecState next = state_;
  end_bit = 0;

  if (header->type == FrameType::key) {
    next.version = header->version;
    next.timestamp = r.get(32);
    next.quant_step_64 = r.get(8);
    next.mask = id_mask(r.get64(width), profile_);
    next.profile = profile_;
    if (next.quant_step_64 == 0) return rule_error(ErrorCode::malformed_packet, 6, "quantization step is zero");
    std::array<std::int32_t, 2 * kMaxPointCount> values{};
    reset_for_key(next);
    bool coded = false;  // version 2: the points went through the arithmetic coder
    if (next.mask && next.version >= 2) {
      const unsigned shift = r.get(kKeyShiftBits);
      if (shift > kMaxKeyShift)
        return rule_error(ErrorCode::malformed_packet, 8, "key frame shift " + std::to_string(shift) + " over 12");
      if (r.error()) return rule_error(ErrorCode::malformed_packet, 1, "key frame truncated");
      ArithmeticDecoder dec(r);
      DecodeSide side{dec};
      if (!code_key_body(side, next, next.mask, shift, values))
        return rule_error(ErrorCode::malformed_packet, 10, "escape code longer than 32 bits");
      end_bit = dec.end_bit_position();
      if (end_bit > r.size_bits()) return rule_error(ErrorCode::malformed_packet, 1, "key frame truncated");
      if (!dec.termination_matches())
        return rule_error(ErrorCode::malformed_packet, 11, "arithmetic coder termination bits do not match");
      coded = true;
    } else if (next.mask) {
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
    if (!coded) end_bit = r.bit_position();
  } else {
    if (!state_.synced)
      return rule_error(
          ErrorCode::missing_reference, 9,
          "predicted frame " + std::to_string(header->frame_number) + " but no key frame decoded since the last loss");
    if (header->version != state_.version)
      return rule_error(ErrorCode::malformed_packet, 2,
                        "predicted frame of version " + std::to_string(header->version) +
                            " after a key frame of version " + std::to_string(state_.version));
    const unsigned modulus = frame_number_modulus(header->version);
    if (header->frame_number != (state_.frame_number + 1) % modulus)
      return rule_error(ErrorCode::missing_reference, 9,
                        "predicted frame " + std::to_string(header->frame_number) + " refers to frame " +
                            std::to_string((header->frame_number + modulus - 1) % modulus) + ", decoder holds frame " +
                            std::to_string(state_.frame_number));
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
  return next;
}

namespace {
// [R11] the payload ends in the byte holding the last frame's last bit, padded with zeros.
Result<void> check_payload_end(std::span<const std::uint8_t> payload, std::size_t end_bit) {
  if ((end_bit + 7) / 8 != payload.size())
    return rule_error(ErrorCode::malformed_packet, 11,
                      "payload has " + std::to_string(payload.size()) + " bytes, the frames code " +
                          std::to_string((end_bit + 7) / 8));
  if (end_bit % 8) {
    const unsigned pad_bits = 8 - end_bit % 8;
    if (payload.back() & ((1u << pad_bits) - 1u))
      return rule_error(ErrorCode::malformed_packet, 11, "padding bits are not zero");
  }
  return {};
}

// Whether every bit from pos to the end is zero: padding, not another frame (a frame never
// starts with version 0).
bool only_zeros_after(std::span<const std::uint8_t> payload, std::size_t pos) {
  BitReader r(payload);
  for (std::size_t i = pos; i < r.size_bits(); ++i)
    if (r.bit_at(i)) return false;
  return true;
}
}  // namespace

Result<Frame> FrameDecoder::decode(std::span<const std::uint8_t> payload) {
  if (payload.size() > limits_.max_payload_bytes)
    return rule_error(ErrorCode::malformed_packet, 12,
                      "payload of " + std::to_string(payload.size()) + " bytes exceeds the limit");
  std::size_t end_bit = 0;
  FrameType type{};
  auto next = decode_one(payload, 0, end_bit, type);
  if (!next) return next.error();
  if (auto end = check_payload_end(payload, end_bit); !end) return end.error();
  state_ = *next;
  return state_.frame();
}

FrameDecoder::Decoded FrameDecoder::decode_frames(std::span<const std::uint8_t> payload) {
  Decoded out;
  if (payload.size() > limits_.max_payload_bytes) {
    out.error = rule_error(ErrorCode::malformed_packet, 12,
                           "payload of " + std::to_string(payload.size()) + " bytes exceeds the limit");
    return out;
  }
  std::size_t start = 0;
  while (true) {
    std::size_t end_bit = 0;
    FrameType type{};
    auto next = decode_one(payload, start, end_bit, type);
    if (!next) {
      out.error = next.error();
      return out;
    }
    const bool last = (end_bit + 7) / 8 >= payload.size() || only_zeros_after(payload, end_bit);
    if (last)
      if (auto end = check_payload_end(payload, end_bit); !end) {
        out.error = end.error();
        return out;
      }
    if (!last && out.frames.size() + 1 >= kMaxFramesPerPayload) {
      out.error = rule_error(ErrorCode::malformed_packet, 13,
                             "more than " + std::to_string(kMaxFramesPerPayload) + " frames in one payload");
      return out;
    }
    state_ = *next;
    out.frames.push_back(state_.frame());
    out.state_hashes.push_back(state_.hash());
    out.types.push_back(type);
    if (last) return out;
    start = end_bit;
  }
}

}  // namespace mbasic::protocol
