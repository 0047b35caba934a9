#include "mbasic/protocol/control.hpp"

#include <cmath>
#include <cstring>

#include <sodium.h>

namespace mbasic::protocol {
namespace {

// std::bit_cast, which Emscripten 3.1.6's libc++ (the browser viewer's) lacks; both compilers
// have the builtin.
template <class To, class From>
To bit_cast(const From& from) noexcept {
  static_assert(sizeof(To) == sizeof(From));
  return __builtin_bit_cast(To, from);
}

Error rule_error(int rule, const std::string& what) {
  return make_error(ErrorCode::malformed_packet, "[R" + std::to_string(rule) + "] " + what, rule);
}

class Writer {
 public:
  void u8(std::uint32_t v) { out.push_back(static_cast<std::uint8_t>(v)); }
  void u16(std::uint32_t v) {
    u8(v >> 8);
    u8(v);
  }
  void u32(std::uint32_t v) {
    u16(v >> 16);
    u16(v & 0xFFFF);
  }
  void f64(double d) {
    const auto bits = bit_cast<std::uint64_t>(d);
    u32(static_cast<std::uint32_t>(bits >> 32));
    u32(static_cast<std::uint32_t>(bits));
  }
  void f32(float f) { u32(bit_cast<std::uint32_t>(f)); }
  void bytes(std::span<const std::uint8_t> b) { out.insert(out.end(), b.begin(), b.end()); }
  void str(const std::string& s) {
    u8(static_cast<std::uint32_t>(s.size()));
    out.insert(out.end(), s.begin(), s.end());
  }
  std::vector<std::uint8_t> out;
};

// Reads big-endian fields; a read past the end sets a sticky error (checked once).
class Reader {
 public:
  explicit Reader(std::span<const std::uint8_t> d) : d_(d) {}
  std::uint32_t u8() { return take(1) ? d_[pos_ - 1] : 0; }
  std::uint32_t u16() {
    const auto a = u8();
    return (a << 8) | u8();
  }
  std::uint32_t u32() {
    const auto a = u16();
    return (a << 16) | u16();
  }
  double f64() {
    const std::uint64_t hi = u32();
    return bit_cast<double>((hi << 32) | u32());
  }
  float f32() { return bit_cast<float>(u32()); }
  std::span<const std::uint8_t> bytes(std::size_t n) {
    if (!take(n)) return {};
    return d_.subspan(pos_ - n, n);
  }
  std::string str() {
    const auto n = u8();
    const auto b = bytes(n);
    return std::string(b.begin(), b.end());
  }
  bool error() const { return error_; }
  bool at_end() const { return pos_ == d_.size(); }

 private:
  bool take(std::size_t n) {
    if (error_ || d_.size() - pos_ < n) {
      error_ = true;
      return false;
    }
    pos_ += n;
    return true;
  }
  std::span<const std::uint8_t> d_;
  std::size_t pos_ = 0;
  bool error_ = false;
};

bool printable(const std::string& s) {
  for (unsigned char c : s)
    if (c < 0x20 || c > 0x7E) return false;
  return true;
}

struct BodyWriter {
  Writer& w;
  void operator()(const Hello& m) {
    w.u16(m.version);
    w.u32(m.capabilities);
    w.u8(m.profile);
    w.bytes(m.nonce);
    w.u16(m.media_port);
    w.str(m.software);
  }
  void operator()(const Auth& m) { w.bytes(m.mac); }
  void operator()(const SessionParams& m) {
    w.u32(m.ssrc);
    w.u8(m.payload_type);
    w.u16(m.quant_step_64);
    w.u32(m.key_interval_ms);
    w.u16(m.media_port);
    w.u8(m.secure ? 1 : 0);
    w.str(m.multicast_group);
    w.u8(static_cast<std::uint32_t>(m.profile));
    w.u8(m.tag_bytes);
  }
  void operator()(const Calibration& m) {
    w.f64(m.fx);
    w.f64(m.fy);
    w.f64(m.cx);
    w.f64(m.cy);
    w.u16(m.width);
    w.u16(m.height);
    w.u32(static_cast<std::uint32_t>(m.neutral.valid_mask >> 32));
    w.u32(static_cast<std::uint32_t>(m.neutral.valid_mask));
    for (std::size_t i = 0; i < kMaxPointCount; ++i) {
      if (!((m.neutral.valid_mask >> i) & 1u)) continue;
      w.f32(static_cast<float>(m.neutral.position[i].x));
      w.f32(static_cast<float>(m.neutral.position[i].y));
    }
    w.u32(static_cast<std::uint32_t>(m.jpeg.size()));
    w.bytes(m.jpeg);
  }
  void operator()(const KeyFrameRequest&) {}
  void operator()(const ReceiverReport& m) {
    w.u32(m.ssrc);
    w.u8(m.fraction_lost);
    w.u32(static_cast<std::uint32_t>(m.cumulative_lost));
    w.u32(m.highest_sequence);
    w.u32(m.jitter);
    w.u32(m.late);
    w.u32(m.duplicates);
    w.u32(m.rejected);
  }
  void operator()(const Bye& m) {
    w.u8(static_cast<std::uint32_t>(m.reason));
    w.str(m.text);
  }
  void operator()(const StreamPosition& m) {
    w.u32(m.ssrc);
    w.u16(static_cast<std::uint32_t>(m.next_extended_sequence >> 32) & 0xFFFFu);
    w.u32(static_cast<std::uint32_t>(m.next_extended_sequence));
  }
};

constexpr ControlType type_of(const ControlMessage& m) { return static_cast<ControlType>(m.index() + 1); }

// Long on purpose: one case per message type, each its layout of docs/protocol.md section 5.
Result<ControlMessage> parse_body(ControlType type, std::span<const std::uint8_t> body) {
  Reader r(body);
  ControlMessage out;
  switch (type) {
    case ControlType::hello: {
      Hello m;
      m.version = static_cast<std::uint16_t>(r.u16());
      m.capabilities = r.u32();
      m.profile = static_cast<std::uint8_t>(r.u8());
      const auto n = r.bytes(kSessionNonceBytes);
      if (!n.empty()) std::memcpy(m.nonce.data(), n.data(), n.size());
      m.media_port = static_cast<std::uint16_t>(r.u16());
      m.software = r.str();
      if (!r.error() && !printable(m.software)) return rule_error(34, "hello: software name is not printable ASCII");
      out = std::move(m);
      break;
    }
    case ControlType::auth: {
      Auth m;
      const auto b = r.bytes(32);
      if (!b.empty()) std::memcpy(m.mac.data(), b.data(), 32);
      out = m;
      break;
    }
    case ControlType::session: {
      SessionParams m;
      m.ssrc = r.u32();
      m.payload_type = static_cast<std::uint8_t>(r.u8());
      m.quant_step_64 = static_cast<std::uint16_t>(r.u16());
      m.key_interval_ms = r.u32();
      m.media_port = static_cast<std::uint16_t>(r.u16());
      const auto secure = r.u8();
      m.multicast_group = r.str();
      const auto profile = r.u8();
      m.tag_bytes = static_cast<std::uint8_t>(r.u8());
      if (!r.error()) {
        if (!valid_tag_bytes(m.tag_bytes))
          return rule_error(33, "session: tag length " + std::to_string(m.tag_bytes) + " bytes is not 16 or 10");
        if (profile > kMaxPointProfile)
          return rule_error(
              33, "session: point profile " + std::to_string(profile) + " is not one this build decodes (0 to 3)");
        if (m.payload_type < 96 || m.payload_type > 127) return rule_error(33, "session: payload type outside 96..127");
        if (m.quant_step_64 < 1 || m.quant_step_64 > 255)
          return rule_error(33, "session: quantization step outside 1..255");
        if (m.key_interval_ms < 1 || m.key_interval_ms > 60000)
          return rule_error(33, "session: key interval outside 1..60000 ms");
        if (m.media_port == 0) return rule_error(33, "session: media port is 0");
        if (secure > 1) return rule_error(33, "session: secure flag is not 0 or 1");
        if (m.multicast_group.size() > 63 || !printable(m.multicast_group))
          return rule_error(34, "session: multicast group is not a printable address");
      }
      m.secure = secure == 1;
      m.profile = static_cast<PointProfile>(profile);
      out = std::move(m);
      break;
    }
    case ControlType::calibration: {
      Calibration m;
      m.fx = r.f64();
      m.fy = r.f64();
      m.cx = r.f64();
      m.cy = r.f64();
      m.width = static_cast<std::uint16_t>(r.u16());
      m.height = static_cast<std::uint16_t>(r.u16());
      const std::uint64_t high = r.u32();
      const std::uint64_t mask = (high << 32) | r.u32();
      if (!r.error() && (mask >> kMaxPointCount)) return rule_error(33, "calibration: mask has bits past the irises");
      for (std::size_t i = 0; i < kMaxPointCount && !r.error(); ++i) {
        if (!((mask >> i) & 1u)) continue;
        const double x = r.f32(), y = r.f32();
        m.neutral.set(static_cast<FeaturePointId>(i), Vec2(x, y), 1.0f);
      }
      const std::uint32_t jpeg_size = r.u32();
      const auto jpeg = r.bytes(jpeg_size);
      m.jpeg.assign(jpeg.begin(), jpeg.end());
      if (!r.error()) {
        if (auto cam = PinholeCamera::create(m.fx, m.fy, m.cx, m.cy, m.width, m.height); !cam)
          return rule_error(33, "calibration: " + cam.error().message);
        if (auto v = validate(m.neutral); !v) return rule_error(33, "calibration: " + v.error().message);
        if (!m.jpeg.empty() && (m.jpeg.size() < 4 || m.jpeg[0] != 0xFF || m.jpeg[1] != 0xD8))
          return rule_error(33, "calibration: neutral frame is not a JPEG");
      }
      out = std::move(m);
      break;
    }
    case ControlType::key_frame_request:
      out = KeyFrameRequest{};
      break;
    case ControlType::receiver_report: {
      ReceiverReport m;
      m.ssrc = r.u32();
      m.fraction_lost = static_cast<std::uint8_t>(r.u8());
      m.cumulative_lost = static_cast<std::int32_t>(r.u32());
      m.highest_sequence = r.u32();
      m.jitter = r.u32();
      m.late = r.u32();
      m.duplicates = r.u32();
      m.rejected = r.u32();
      out = m;
      break;
    }
    case ControlType::bye: {
      Bye m;
      const auto reason = r.u8();
      m.text = r.str();
      if (!r.error()) {
        if (reason > static_cast<std::uint32_t>(ByeReason::shutting_down)) return rule_error(33, "bye: unknown reason");
        if (!printable(m.text)) return rule_error(34, "bye: text is not printable ASCII");
      }
      m.reason = static_cast<ByeReason>(reason);
      out = std::move(m);
      break;
    }
    case ControlType::stream_position: {
      StreamPosition m;
      m.ssrc = r.u32();
      const std::uint64_t high = r.u16();
      m.next_extended_sequence = high << 32 | r.u32();
      out = m;
      break;
    }
    default:
      return rule_error(30, "unknown control message type " + std::to_string(static_cast<int>(type)));
  }
  if (r.error()) return rule_error(32, "control message body shorter than its layout");
  if (!r.at_end()) return rule_error(32, "control message body longer than its layout");
  return out;
}

bool known_type(std::uint8_t t) { return t >= 1 && t <= static_cast<std::uint8_t>(ControlType::stream_position); }

}  // namespace

std::vector<std::uint8_t> serialize(const ControlMessage& message) {
  Writer body;
  std::visit(BodyWriter{body}, message);
  Writer w;
  w.u8(static_cast<std::uint32_t>(type_of(message)));
  w.u32(static_cast<std::uint32_t>(body.out.size()));
  w.bytes(body.out);
  return std::move(w.out);
}

Result<ControlMessage> parse_control_message(std::span<const std::uint8_t> frame, const ControlLimits& limits) {
  if (frame.size() < kControlHeaderBytes) return rule_error(32, "control message shorter than its header");
  const std::uint8_t type = frame[0];
  if (!known_type(type)) return rule_error(30, "unknown control message type " + std::to_string(type));
  const std::uint32_t len =
      std::uint32_t{frame[1]} << 24 | std::uint32_t{frame[2]} << 16 | std::uint32_t{frame[3]} << 8 | frame[4];
  if (len > limits.max_message_bytes)
    return rule_error(31, "control message of " + std::to_string(len) + " bytes exceeds the cap");
  if (frame.size() - kControlHeaderBytes != len)
    return rule_error(32, "control frame length does not match its header");
  return parse_body(static_cast<ControlType>(type), frame.subspan(kControlHeaderBytes));
}

void ControlFramer::feed(std::span<const std::uint8_t> bytes) {
  buffer_.insert(buffer_.end(), bytes.begin(), bytes.end());
}

Result<std::optional<ControlMessage>> ControlFramer::next() {
  if (poisoned_) return rule_error(31, "control stream already failed");
  if (buffer_.size() < kControlHeaderBytes) {
    // An unknown type is known from the first byte: fail early, do not wait for more.
    if (!buffer_.empty() && !known_type(buffer_[0])) {
      poisoned_ = true;
      return rule_error(30, "unknown control message type " + std::to_string(buffer_[0]));
    }
    return std::optional<ControlMessage>{};
  }
  const std::uint32_t len =
      std::uint32_t{buffer_[1]} << 24 | std::uint32_t{buffer_[2]} << 16 | std::uint32_t{buffer_[3]} << 8 | buffer_[4];
  if (!known_type(buffer_[0]) || len > limits_.max_message_bytes) {
    poisoned_ = true;
    return !known_type(buffer_[0])
               ? rule_error(30, "unknown control message type " + std::to_string(buffer_[0]))
               : rule_error(31, "control message of " + std::to_string(len) + " bytes exceeds the cap");
  }
  if (buffer_.size() - kControlHeaderBytes < len) return std::optional<ControlMessage>{};
  const std::size_t total = kControlHeaderBytes + len;
  auto msg = parse_control_message(std::span(buffer_.data(), total), limits_);
  buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(total));
  if (!msg) {
    poisoned_ = true;
    return msg.error();
  }
  return std::optional<ControlMessage>(std::move(*msg));
}

std::array<std::uint8_t, 32> auth_mac(const Key& psk, std::string_view role, const SessionNonce& peer_nonce,
                                      const SessionNonce& own_nonce) {
  if (sodium_init() < 0) std::abort();  // libsodium cannot run at all: nothing sensible to do
  crypto_generichash_state st;
  crypto_generichash_init(&st, psk.data(), psk.size(), 32);
  static constexpr char kLabel[] = "mbasic v1 auth ";
  crypto_generichash_update(&st, reinterpret_cast<const unsigned char*>(kLabel), sizeof kLabel - 1);
  crypto_generichash_update(&st, reinterpret_cast<const unsigned char*>(role.data()), role.size());
  crypto_generichash_update(&st, peer_nonce.data(), peer_nonce.size());
  crypto_generichash_update(&st, own_nonce.data(), own_nonce.size());
  std::array<std::uint8_t, 32> out{};
  crypto_generichash_final(&st, out.data(), out.size());
  return out;
}

bool auth_mac_matches(const std::array<std::uint8_t, 32>& a, const std::array<std::uint8_t, 32>& b) {
  return sodium_memcmp(a.data(), b.data(), a.size()) == 0;
}

}  // namespace mbasic::protocol
