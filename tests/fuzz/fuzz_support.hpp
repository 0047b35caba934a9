#pragma once
// Shared checks of the fuzz targets: abort() on any broken invariant, so libFuzzer and the
// corpus replay both report it.
#include <cmath>
#include <cstdlib>
#include <span>

#include "mbasic/protocol/frame_codec.hpp"

namespace mbasic::fuzz {

inline protocol::CodecLimits limits() {
  protocol::CodecLimits l;
  l.max_payload_bytes = 1100;
  return l;
}

// A decoder of a profile holding a few frames of a plausible face coded in a bitstream
// version, so predicted payloads of that version get decoded.
inline protocol::FrameDecoder synced_decoder(protocol::Profile profile = protocol::Profile::paper,
                                             unsigned version = protocol::kCodecVersion) {
  protocol::CodecSettings settings;
  settings.profile = profile;
  settings.version = version;
  auto enc = protocol::FrameEncoder::create(settings).value();
  protocol::FrameDecoder dec(limits(), profile);
  for (int i = 0; i < 3; ++i) {
    protocol::Frame f;
    for (std::size_t w = 0; w < point_count(profile); ++w)
      if (const std::size_t k = profile_point(profile, w); k != index(FeaturePointId::chin))
        f.points.set(static_cast<FeaturePointId>(k), Vec2(200.0 + 7.5 * k + i, 150.0 + 3.25 * k - i));
    f.timestamp = 3000u * i;
    if (!dec.decode(enc.encode(f).value().bytes).ok()) std::abort();
  }
  return dec;
}

inline void check_points(const FeaturePointSet& points) {
  if (!validate(points).ok()) std::abort();
  for (std::size_t k = 0; k < kMaxPointCount; ++k) {
    if (!points.valid(static_cast<FeaturePointId>(k))) continue;
    const Vec2 p = points.position[k];
    if (std::abs(p.x) > limits().max_abs_coordinate_px || std::abs(p.y) > limits().max_abs_coordinate_px) std::abort();
  }
}

// The decoder's path of the daemons: a payload of one or more frames. Frames before a refused
// one are kept; nothing decoded leaves the state as it was; every frame valid, inside limits.
inline void check_decode_frames(protocol::FrameDecoder& dec, std::span<const std::uint8_t> payload) {
  const auto before = dec.state_hash();
  const auto d = dec.decode_frames(payload);
  if (d.frames.size() != d.state_hashes.size() || d.frames.size() > protocol::kMaxFramesPerPayload) std::abort();
  if (d.frames.empty() && dec.state_hash() != before) std::abort();
  if (!d.frames.empty() && dec.state_hash() != d.state_hashes.back()) std::abort();
  if (d.error && (d.error->message.empty() || d.error->detail == 0)) std::abort();
  if (!d.error && d.frames.empty()) std::abort();
  for (const auto& f : d.frames) check_points(f.points);
}

inline void check_decode(protocol::FrameDecoder& dec, std::span<const std::uint8_t> payload) {
  {
    protocol::FrameDecoder copy = dec;
    check_decode_frames(copy, payload);
  }
  const auto before = dec.state_hash();
  auto r = dec.decode(payload);
  if (!r.ok()) {
    if (dec.state_hash() != before) std::abort();  // rejected but changed
    if (r.error().message.empty() || r.error().detail == 0) std::abort();
    return;
  }
  check_points(r->points);
}

}  // namespace mbasic::fuzz
