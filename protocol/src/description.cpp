#include "mbasic/protocol/description.hpp"

#include <string>

namespace mbasic::protocol {
namespace {

Error rule_error(int rule, const std::string& what) {
  return make_error(ErrorCode::malformed_packet, "[R" + std::to_string(rule) + "] " + what, rule);
}

// A description is small: the control channel's cap is for the JPEG it never carries.
constexpr std::size_t kMaxDescriptionBytes = kMaxFragments * kFragmentBytes;

}  // namespace

std::vector<std::uint8_t> serialize_description(const StreamDescription& d) {
  std::vector<std::uint8_t> out = serialize(ControlMessage{d.params});
  Calibration c = d.calibration;
  c.jpeg.clear();
  const auto cal = serialize(ControlMessage{c});
  out.insert(out.end(), cal.begin(), cal.end());
  return out;
}

Result<StreamDescription> parse_description(std::span<const std::uint8_t> bytes) {
  ControlFramer framer(ControlLimits{kMaxDescriptionBytes});
  framer.feed(bytes);
  StreamDescription d;
  for (int i = 0; i < 2; ++i) {
    auto m = framer.next();
    if (!m) return m.error();
    if (!*m)
      return rule_error(37,
                        "description: ends inside its " + std::string(i == 0 ? "session parameters" : "calibration"));
    if (i == 0) {
      const auto* p = std::get_if<SessionParams>(&**m);
      if (!p) return rule_error(37, "description: does not start with the session parameters");
      if (p->payload_type == kDescriptionPayloadType)
        return rule_error(37, "description: the media payload type is the description's own (127)");
      d.params = *p;
    } else {
      const auto* c = std::get_if<Calibration>(&**m);
      if (!c) return rule_error(37, "description: the session parameters are not followed by the calibration");
      if (!c->jpeg.empty()) return rule_error(37, "description: carries a neutral frame (it never does)");
      d.calibration = *c;
    }
  }
  if (framer.buffered() != 0) return rule_error(37, "description: bytes after the calibration");
  return d;
}

std::vector<std::uint8_t> serialize_neutral_frame(const Calibration& c) { return serialize(ControlMessage{c}); }

Result<Calibration> parse_neutral_frame(std::span<const std::uint8_t> bytes) {
  ControlFramer framer(ControlLimits{kMaxDescriptionBytes});
  framer.feed(bytes);
  auto m = framer.next();
  if (!m) return m.error();
  if (!*m) return rule_error(37, "neutral frame: ends inside its calibration");
  const auto* c = std::get_if<Calibration>(&**m);
  if (!c) return rule_error(37, "neutral frame: not a calibration");
  if (c->jpeg.empty()) return rule_error(37, "neutral frame: no JPEG");
  if (framer.buffered() != 0) return rule_error(37, "neutral frame: bytes after the calibration");
  return *c;
}

Result<std::vector<std::vector<std::uint8_t>>> fragment_description(std::span<const std::uint8_t> bytes,
                                                                    DescriptionKind kind, std::uint16_t revision) {
  const std::size_t count = bytes.empty() ? 1 : (bytes.size() + kFragmentBytes - 1) / kFragmentBytes;
  if (count > kMaxFragments) return make_error(ErrorCode::invalid_argument, "description: too large for 255 fragments");
  std::vector<std::vector<std::uint8_t>> out;
  for (std::size_t i = 0; i < count; ++i) {
    const auto part = bytes.subspan(i * kFragmentBytes, std::min(kFragmentBytes, bytes.size() - i * kFragmentBytes));
    std::vector<std::uint8_t> f = {static_cast<std::uint8_t>(kind), static_cast<std::uint8_t>(revision >> 8),
                                   static_cast<std::uint8_t>(revision), static_cast<std::uint8_t>(i),
                                   static_cast<std::uint8_t>(count)};
    f.insert(f.end(), part.begin(), part.end());
    out.push_back(std::move(f));
  }
  return out;
}

Result<std::optional<AssembledDescription>> DescriptionAssembler::add(std::span<const std::uint8_t> f) {
  if (f.size() <= kFragmentHeaderBytes)
    return rule_error(36, "description fragment: shorter than its header and one byte");
  if (f.size() > kFragmentHeaderBytes + kFragmentBytes)
    return rule_error(36, "description fragment: longer than a fragment");
  if (f[0] >= kDescriptionKinds) return rule_error(36, "description fragment: unknown kind " + std::to_string(f[0]));
  const auto kind = static_cast<DescriptionKind>(f[0]);
  const auto revision = static_cast<std::uint16_t>(f[1] << 8 | f[2]);
  const std::size_t index = f[3], count = f[4];
  if (count == 0 || index >= count)
    return rule_error(36, "description fragment: index " + std::to_string(index) + " of " + std::to_string(count));
  // Every fragment but the last is full, so the whole is never larger than count fragments.
  if (index + 1 < count && f.size() != kFragmentHeaderBytes + kFragmentBytes)
    return rule_error(36, "description fragment: a fragment before the last is not full");
  Slot& slot = slots_[f[0]];
  if (slot.revision != revision || slot.parts.size() != count) {
    slot.revision = revision;
    slot.parts.assign(count, std::nullopt);
  }
  slot.parts[index] = std::vector<std::uint8_t>(f.begin() + kFragmentHeaderBytes, f.end());
  for (const auto& p : slot.parts)
    if (!p) return std::optional<AssembledDescription>{};
  AssembledDescription whole{kind, {}};
  for (const auto& p : slot.parts) whole.bytes.insert(whole.bytes.end(), p->begin(), p->end());
  slot = {};
  return std::optional<AssembledDescription>{std::move(whole)};
}

Result<std::optional<Calibration>> add_carousel_fragment(DescriptionAssembler& carousel,
                                                         std::span<const std::uint8_t> fragment) {
  auto whole = carousel.add(fragment);
  if (!whole) return whole.error();
  if (!*whole || (*whole)->kind != DescriptionKind::neutral_frame) return std::optional<Calibration>{};
  auto c = parse_neutral_frame((*whole)->bytes);
  if (!c) return c.error();
  return std::optional<Calibration>(std::move(*c));
}

}  // namespace mbasic::protocol
