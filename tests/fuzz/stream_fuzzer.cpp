// Stateful fuzz target: a sequence of datagrams with fuzzed sequence numbers, timestamps,
// SSRCs and payloads, through PacketOpener (keyed and insecure) and the frame decoder.
// Input: records of [len:1][flags:1][seq:2][ts:4][payload:len]; flags bit 0 picks a
// foreign SSRC, bit 1 seals with the right key (else the bytes go in as they are), bit 4
// seals with 80-bit tags (an opener of each tag length sees every datagram); bits 5-7 advance
// the clock by that many 10 ms steps. What the keyed opener accepts also goes through a
// ReorderBuffer (the decoders' jitter buffer) and a second decoder in the order it releases.
#include <cstdint>
#include <cstdlib>
#include <optional>
#include <span>
#include <utility>
#include <vector>

#include "fuzz_support.hpp"
#include "mbasic/protocol/reorder_buffer.hpp"
#include "mbasic/protocol/rtp.hpp"
#include "mbasic/protocol/secure.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace mbasic::protocol;
  Key key{};
  key.fill(0x5A);
  const std::uint32_t ssrc = 0x0BADF00D;
  PacketOpener keyed(key, ssrc), keyed_short(key, ssrc, kDefaultPayloadType, kShortTagBytes),
      open_mode(std::nullopt, ssrc);
  FrameDecoder decoder = mbasic::fuzz::synced_decoder();
  // The jitter buffer: released in increasing sequence order, never more held than it holds,
  // a push refused exactly when its turn has passed.
  constexpr std::int64_t kDelayUs = 33333, kStepUs = 10000;
  constexpr std::size_t kCapacity = 8;
  ReorderBuffer<std::pair<std::uint64_t, std::vector<std::uint8_t>>> reorder(kDelayUs, kCapacity);
  FrameDecoder reordered = mbasic::fuzz::synced_decoder();
  std::optional<std::uint64_t> next_ext;
  std::int64_t now_us = 0;
  auto release = [&](bool all) {
    while (auto r = reorder.pop(now_us, all)) {
      if (next_ext && r->item.first < *next_ext) std::abort();
      if (r->after_gap != (next_ext && r->item.first != *next_ext)) std::abort();
      next_ext = r->item.first + 1;
      if (r->after_gap) reordered.note_loss();
      mbasic::fuzz::check_decode(reordered, r->item.second);
    }
    if (reorder.size() >= kCapacity) std::abort();
  };
  std::size_t pos = 0;
  while (pos + 8 <= size) {
    const std::size_t len = data[pos];
    const std::uint8_t flags = data[pos + 1];
    const auto seq = static_cast<std::uint16_t>(data[pos + 2] << 8 | data[pos + 3]);
    const std::uint32_t ts = std::uint32_t{data[pos + 4]} << 24 | std::uint32_t{data[pos + 5]} << 16 |
                             std::uint32_t{data[pos + 6]} << 8 | data[pos + 7];
    pos += 8;
    const std::size_t n = std::min(len, size - pos);
    const std::span<const std::uint8_t> payload(data + pos, n);
    pos += n;
    const std::uint32_t which_ssrc = (flags & 1) ? ssrc ^ 0xFFFF : ssrc;
    std::vector<std::uint8_t> datagram;
    if (flags & 2) {
      PacketSealer sealer(key, which_ssrc, seq, kDefaultPayloadType, (flags & 16) ? kShortTagBytes : kTagBytes);
      datagram = sealer.seal(payload, ts, flags & 4).value();
    } else {
      RtpHeader h{bool(flags & 4), kDefaultPayloadType, seq, ts, which_ssrc};
      const auto hb = serialize(h);
      datagram.assign(hb.begin(), hb.end());
      datagram.insert(datagram.end(), payload.begin(), payload.end());
    }
    const auto received_before = keyed.sequence().received();
    auto r = keyed.open(datagram);
    if (!r.ok() && keyed.sequence().received() != received_before) std::abort();
    if (r.ok()) {
      if (which_ssrc != ssrc || !(flags & 2) || (flags & 16)) std::abort();  // unauthenticated got through
      mbasic::fuzz::check_decode(decoder, r->payload);
      const std::uint64_t ext = r->extended_sequence;
      const bool due = !next_ext || ext >= *next_ext;
      if (!next_ext && reorder.empty()) next_ext = ext;
      if (reorder.push(ext, {ext, std::vector<std::uint8_t>(r->payload.begin(), r->payload.end())}, now_us) != due)
        std::abort();
      release(false);
    }
    const auto short_before = keyed_short.sequence().received();
    auto s = keyed_short.open(datagram);
    if (!s.ok() && keyed_short.sequence().received() != short_before) std::abort();
    if (s.ok()) {
      if (which_ssrc != ssrc || !(flags & 2) || !(flags & 16)) std::abort();
      mbasic::fuzz::check_decode(decoder, s->payload);
    }
    auto plain = open_mode.open(datagram);
    if (plain.ok()) mbasic::fuzz::check_decode(decoder, plain->payload);
    if (flags & 8) decoder.note_loss();
    now_us += kStepUs * (flags >> 5);
    release(false);
  }
  release(true);
  if (!reorder.empty()) std::abort();
  return 0;
}
