#include "mbasic/protocol/secure.hpp"

#include <sys/stat.h>

#include <algorithm>
#include <cassert>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <sstream>

#include <sodium.h>

namespace mbasic::protocol {
namespace {

// libsodium must be initialised once before use; sodium_init() is idempotent and
// thread-safe, so a function-local static is enough (no global mutable state of ours).
void ensure_sodium() {
  static const int ok = sodium_init();
  (void)ok;
}

Error rule_error(ErrorCode code, int rule, const std::string& what) {
  return make_error(code, "[R" + std::to_string(rule) + "] " + what, rule);
}

void le64(std::uint64_t v, std::uint8_t* out) {
  for (int i = 0; i < 8; ++i) out[i] = static_cast<std::uint8_t>(v >> (8 * i));
}

}  // namespace

std::array<std::uint8_t, kTagBytes> aead_tag(const Key& key, const std::array<std::uint8_t, 12>& nonce,
                                             std::span<const std::uint8_t> ad,
                                             std::span<const std::uint8_t> ciphertext) {
  ensure_sodium();
  // RFC 8439 2.8: the one-time key is the first half of ChaCha20's block 0; the MAC covers
  // the associated data and the ciphertext, each padded to 16 bytes, then both lengths.
  std::array<std::uint8_t, 64> block0{};
  crypto_stream_chacha20_ietf(block0.data(), block0.size(), nonce.data(), key.data());
  crypto_onetimeauth_poly1305_state st;
  crypto_onetimeauth_poly1305_init(&st, block0.data());
  static constexpr std::array<std::uint8_t, 16> zeros{};
  // (An empty span may have no address; libsodium's arguments are declared nonnull.)
  if (!ad.empty()) crypto_onetimeauth_poly1305_update(&st, ad.data(), ad.size());
  crypto_onetimeauth_poly1305_update(&st, zeros.data(), (16 - ad.size() % 16) % 16);
  if (!ciphertext.empty()) crypto_onetimeauth_poly1305_update(&st, ciphertext.data(), ciphertext.size());
  crypto_onetimeauth_poly1305_update(&st, zeros.data(), (16 - ciphertext.size() % 16) % 16);
  std::array<std::uint8_t, 16> lengths{};
  le64(ad.size(), lengths.data());
  le64(ciphertext.size(), lengths.data() + 8);
  crypto_onetimeauth_poly1305_update(&st, lengths.data(), lengths.size());
  std::array<std::uint8_t, kTagBytes> tag{};
  crypto_onetimeauth_poly1305_final(&st, tag.data());
  sodium_memzero(block0.data(), block0.size());
  return tag;
}

namespace {

// The payload of a sealed datagram whose extended sequence number is ext, if its tag (the
// last tag_bytes) verifies there.
// ad_bytes: the authenticated clear bytes at the datagram's start (the RTP header, and a
// description's prefix).
bool decrypt_at(const Key& key, std::uint32_t ssrc, std::uint64_t ext, std::span<const std::uint8_t> d,
                std::size_t tag_bytes, std::vector<std::uint8_t>& payload, std::size_t ad_bytes = kRtpHeaderBytes) {
  const auto body = d.subspan(ad_bytes);
  payload.resize(body.size() - tag_bytes);
  const auto nonce = media_nonce(ssrc, ext);
  if (tag_bytes == kTagBytes) {
    unsigned long long plen = 0;
    return crypto_aead_chacha20poly1305_ietf_decrypt(payload.data(), &plen, nullptr, body.data(), body.size(), d.data(),
                                                     ad_bytes, nonce.data(), key.data()) == 0;
  }
  // A truncated tag: the full one recomputed, its first tag_bytes compared in constant
  // time, and only then the payload deciphered (ChaCha20 from block 1, as the AEAD does).
  const auto ciphertext = body.first(body.size() - tag_bytes);
  const auto expected = aead_tag(key, nonce, d.first(ad_bytes), ciphertext);
  if (sodium_memcmp(expected.data(), body.data() + ciphertext.size(), tag_bytes) != 0) return false;
  if (!ciphertext.empty())
    crypto_stream_chacha20_ietf_xor_ic(payload.data(), ciphertext.data(), ciphertext.size(), nonce.data(), 1,
                                       key.data());
  return true;
}

}  // namespace

Result<Key> parse_key_file_text(std::string_view text) {
  std::string hex;
  for (char c : text) {
    if (std::isspace(static_cast<unsigned char>(c))) continue;
    if (!std::isxdigit(static_cast<unsigned char>(c)))
      return make_error(ErrorCode::parse_error, "key file: non-hexadecimal character");
    hex.push_back(c);
  }
  if (hex.size() != 2 * kKeyBytes)
    return make_error(ErrorCode::parse_error,
                      "key file: expected 64 hexadecimal digits, found " + std::to_string(hex.size()));
  Key key{};
  for (std::size_t i = 0; i < kKeyBytes; ++i)
    key[i] = static_cast<std::uint8_t>(std::stoul(hex.substr(2 * i, 2), nullptr, 16));
  return key;
}

Result<Key> load_key_file(const std::string& path) {
  // A key others can read is a key others have: refused, as ssh refuses an open private key.
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode) && (st.st_mode & (S_IRWXG | S_IRWXO))) {
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    return make_error(ErrorCode::invalid_argument, "key file " + path + " is open to others (mode " + mode +
                                                       "): it must be readable by its owner only (chmod 600 " + path +
                                                       ")");
  }
  std::ifstream in(path);
  if (!in) return make_error(ErrorCode::io_error, "key file " + path + ": cannot be read");
  std::stringstream ss;
  ss << in.rdbuf();
  auto key = parse_key_file_text(ss.str());
  if (!key) return make_error(key.error().code, path + ": " + key.error().message);
  return key;
}

SessionNonce random_session_nonce() {
  ensure_sodium();
  SessionNonce n{};
  randombytes_buf(n.data(), n.size());
  return n;
}

std::uint32_t random_u32() {
  ensure_sodium();
  return randombytes_random();
}

Key derive_media_key(const Key& psk, const SessionNonce& enc, std::uint32_t ssrc) {
  ensure_sodium();
  crypto_generichash_state st;
  crypto_generichash_init(&st, psk.data(), psk.size(), kKeyBytes);
  static constexpr char kLabel[] = "mbasic v1 media key";
  crypto_generichash_update(&st, reinterpret_cast<const unsigned char*>(kLabel), sizeof kLabel - 1);
  crypto_generichash_update(&st, enc.data(), enc.size());
  const std::uint8_t s[4] = {static_cast<std::uint8_t>(ssrc >> 24), static_cast<std::uint8_t>(ssrc >> 16),
                             static_cast<std::uint8_t>(ssrc >> 8), static_cast<std::uint8_t>(ssrc)};
  crypto_generichash_update(&st, s, sizeof s);
  Key out{};
  crypto_generichash_final(&st, out.data(), out.size());
  return out;
}

std::array<std::uint8_t, 12> media_nonce(std::uint32_t ssrc, std::uint64_t ext) noexcept {
  std::array<std::uint8_t, 12> n{};
  for (int i = 0; i < 4; ++i) n[2 + i] = static_cast<std::uint8_t>(ssrc >> (24 - 8 * i));
  for (int i = 0; i < 6; ++i) n[6 + i] = static_cast<std::uint8_t>(ext >> (40 - 8 * i));
  return n;
}

PacketSealer::PacketSealer(std::optional<Key> key, std::uint32_t ssrc, std::uint64_t first_extended,
                           std::uint8_t payload_type, std::size_t tag_bytes)
    : key_(key), ssrc_(ssrc), next_ext_(first_extended), payload_type_(payload_type), tag_bytes_(tag_bytes) {
  assert(valid_tag_bytes(tag_bytes));
  ensure_sodium();
}

Result<std::vector<std::uint8_t>> PacketSealer::seal(std::span<const std::uint8_t> payload, std::uint32_t timestamp,
                                                     bool marker) {
  return seal_with(payload, timestamp, marker, payload_type_, {}, tag_bytes_);
}

Result<std::vector<std::uint8_t>> PacketSealer::seal_description(std::span<const std::uint8_t> fragment,
                                                                 std::uint32_t timestamp,
                                                                 const SessionNonce& encoder_nonce) {
  std::array<std::uint8_t, kDescriptionPrefixBytes> prefix{};
  prefix[0] = kDescriptionDatagramVersion;
  std::copy(encoder_nonce.begin(), encoder_nonce.end(), prefix.begin() + 1);
  const auto rollover = static_cast<std::uint32_t>(next_ext_ >> 16);
  for (int i = 0; i < 4; ++i) prefix[1 + kSessionNonceBytes + i] = static_cast<std::uint8_t>(rollover >> (24 - 8 * i));
  return seal_with(fragment, timestamp, false, kDescriptionPayloadType, prefix, kTagBytes);
}

Result<std::vector<std::uint8_t>> PacketSealer::seal_with(std::span<const std::uint8_t> payload,
                                                          std::uint32_t timestamp, bool marker,
                                                          std::uint8_t payload_type,
                                                          std::span<const std::uint8_t> prefix, std::size_t tag_bytes) {
  const std::size_t ad = kRtpHeaderBytes + prefix.size();
  const std::size_t size = ad + payload.size() + (key_ ? tag_bytes : 0);
  if (size > kMaxDatagramBytes)
    return make_error(ErrorCode::invalid_argument, "seal: datagram would exceed 1200 bytes");
  // 2^48 datagrams (300 years at 30 fps): the nonce would repeat; a new session is needed.
  if (next_ext_ > kMaxExtendedSequence)
    return make_error(ErrorCode::invalid_argument, "seal: the stream's 48-bit sequence space is used up");
  RtpHeader h{marker, payload_type, static_cast<std::uint16_t>(next_ext_), timestamp, ssrc_};
  const auto header = serialize(h);
  std::vector<std::uint8_t> out(size);
  std::copy(header.begin(), header.end(), out.begin());
  std::copy(prefix.begin(), prefix.end(), out.begin() + kRtpHeaderBytes);
  if (key_) {
    const auto nonce = media_nonce(ssrc_, next_ext_);
    std::array<std::uint8_t, kTagBytes> tag{};
    unsigned long long tag_len = 0;
    crypto_aead_chacha20poly1305_ietf_encrypt_detached(out.data() + ad, tag.data(), &tag_len, payload.data(),
                                                       payload.size(), out.data(), ad, nullptr, nonce.data(),
                                                       key_->data());
    std::copy_n(tag.begin(), tag_bytes, out.begin() + static_cast<std::ptrdiff_t>(ad + payload.size()));
  } else {
    std::copy(payload.begin(), payload.end(), out.begin() + static_cast<std::ptrdiff_t>(ad));
  }
  ++next_ext_;
  return out;
}

PacketOpener::PacketOpener(std::optional<Key> key, std::uint32_t ssrc, std::uint8_t payload_type, std::size_t tag_bytes)
    : key_(key), ssrc_(ssrc), payload_type_(payload_type), tag_bytes_(tag_bytes), tracker_(true) {
  assert(valid_tag_bytes(tag_bytes));
  ensure_sodium();
}

std::optional<std::uint64_t> PacketOpener::place_by_position(std::uint16_t seq) const noexcept {
  if (!position_) return std::nullopt;
  const std::uint64_t at = nearest_extended(*position_, seq);
  if (tracker_.started() && at <= tracker_.highest_extended()) return std::nullopt;
  return at;
}

Result<RtpHeader> PacketOpener::header_of(std::span<const std::uint8_t> d) const {
  auto header = parse_rtp_header(d);
  if (!header) return header.error();
  if (header->ssrc != ssrc_)
    return rule_error(ErrorCode::malformed_packet, 23, "datagram from foreign SSRC " + std::to_string(header->ssrc));
  const bool description = header->payload_type == kDescriptionPayloadType;
  if (header->payload_type != payload_type_ && !description)
    return rule_error(ErrorCode::malformed_packet, 24,
                      "unexpected RTP payload type " + std::to_string(header->payload_type));
  if (description) {
    if (d.size() < kRtpHeaderBytes + kDescriptionPrefixBytes + (key_ ? kTagBytes : 0))
      return rule_error(ErrorCode::malformed_packet, 35, "description datagram too short for its prefix and tag");
    if (d[kRtpHeaderBytes] != kDescriptionDatagramVersion)
      return rule_error(ErrorCode::unsupported, 35,
                        "description datagram of version " + std::to_string(d[kRtpHeaderBytes]));
  } else if (key_ && d.size() < kRtpHeaderBytes + tag_bytes_) {
    return rule_error(ErrorCode::malformed_packet, 25, "datagram too short for its authentication tag");
  }
  return header;
}

namespace {

// The extended sequence number a description datagram's prefix names for itself.
std::uint64_t described_place(std::span<const std::uint8_t> d, std::uint16_t seq) {
  std::uint64_t rollover = 0;
  for (int i = 0; i < 4; ++i) rollover = rollover << 8 | d[kRtpHeaderBytes + 1 + kSessionNonceBytes + i];
  return rollover << 16 | seq;
}

}  // namespace

Result<OpenedDescription> open_description(std::span<const std::uint8_t> d, const std::optional<Key>& psk) {
  ensure_sodium();
  auto header = parse_rtp_header(d);
  if (!header) return header.error();
  if (header->payload_type != kDescriptionPayloadType)
    return rule_error(ErrorCode::malformed_packet, 24,
                      "not a description datagram (payload type " + std::to_string(header->payload_type) + ")");
  if (d.size() < kRtpHeaderBytes + kDescriptionPrefixBytes + (psk ? kTagBytes : 0))
    return rule_error(ErrorCode::malformed_packet, 35, "description datagram too short for its prefix and tag");
  if (d[kRtpHeaderBytes] != kDescriptionDatagramVersion)
    return rule_error(ErrorCode::unsupported, 35,
                      "description datagram of version " + std::to_string(d[kRtpHeaderBytes]));
  OpenedDescription out;
  out.ssrc = header->ssrc;
  out.extended_sequence = described_place(d, header->sequence);
  if (out.extended_sequence > kMaxExtendedSequence)
    return rule_error(ErrorCode::malformed_packet, 35,
                      "description datagram: rollover count past the 48-bit sequence space");
  std::copy_n(d.begin() + kRtpHeaderBytes + 1, kSessionNonceBytes, out.encoder_nonce.begin());
  constexpr std::size_t ad = kRtpHeaderBytes + kDescriptionPrefixBytes;
  if (!psk) {
    out.fragment.assign(d.begin() + ad, d.end());
    return out;
  }
  out.media_key = derive_media_key(*psk, out.encoder_nonce, out.ssrc);
  if (!decrypt_at(*out.media_key, out.ssrc, out.extended_sequence, d, kTagBytes, out.fragment, ad))
    return rule_error(ErrorCode::auth_failed, 27, "description datagram: authentication tag does not verify");
  return out;
}

Result<OpenedPacket> PacketOpener::open(std::span<const std::uint8_t> d) {
  auto header = header_of(d);
  if (!header) {
    ++rejected_;
    return header.error();
  }
  // Replay check first, on a copy: the real state moves only after the tag verifies.
  SequenceTracker trial = tracker_;
  std::uint64_t tracked = 0;
  const auto verdict = trial.update(header->sequence, &tracked);
  // The sender's stream position places the packet too, but only ahead of all received (a
  // place behind is the replay window's to judge). A packet the tracker reads as old that
  // the position places ahead is a cycle or more later (an outage of 65,436..65,535
  // datagrams, modulo a cycle): the tag decides, not the window.
  const std::optional<std::uint64_t> told = place_by_position(header->sequence);
  if ((verdict == SequenceTracker::Verdict::duplicate || verdict == SequenceTracker::Verdict::too_old) && !told) {
    ++rejected_;
    ++replays_;
    return rule_error(
        ErrorCode::replayed, 26,
        "sequence number " + std::to_string(header->sequence) + " already received or older than the replay window");
  }
  const bool tracker_placed =
      verdict == SequenceTracker::Verdict::accepted || verdict == SequenceTracker::Verdict::late;
  // The places this packet may have, most likely first: the tracker's reading; the one the
  // sender's stream position gives; after a large jump, a jump forward of less than a cycle.
  std::array<std::uint64_t, 4> places{};
  std::size_t n_places = 0;
  auto add_place = [&](std::uint64_t ext) {
    for (std::size_t i = 0; i < n_places; ++i)
      if (places[i] == ext) return;
    places[n_places++] = ext;
  };
  const bool description = header->payload_type == kDescriptionPayloadType;
  if (tracker_placed) add_place(tracked);
  if (told) add_place(*told);
  if (verdict == SequenceTracker::Verdict::probation) add_place(tracker_.forward_extended(header->sequence));
  // A description names its own place; with a key only its tag can make that count.
  if (description && key_ && !tracker_placed) {
    const std::uint64_t named = described_place(d, header->sequence);
    if (named <= kMaxExtendedSequence && (!tracker_.started() || named > tracker_.highest_extended()) &&
        n_places < places.size())
      add_place(named);
  }
  const std::size_t ad_bytes = description ? kRtpHeaderBytes + kDescriptionPrefixBytes : kRtpHeaderBytes;
  const std::size_t tag_bytes = description ? kTagBytes : tag_bytes_;

  OpenedPacket out;
  out.header = *header;
  out.description = description;
  out.verdict = tracker_placed ? verdict : SequenceTracker::Verdict::accepted;
  auto take_place = [&](std::uint64_t ext) {
    out.extended_sequence = ext;
    if (tracker_placed && ext == tracked) tracker_ = trial;
    else tracker_.resync(ext);
  };
  if (!key_) {
    // No tag to tell the places apart: the tracker's reading unless the sender's position
    // is more than a dropout away from it; a jump without a position waits for the next
    // packet to confirm it (the pending jump is kept: nothing here is authenticated).
    const auto far = [](std::uint64_t a, std::uint64_t b) {
      return (a > b ? a - b : b - a) >= SequenceTracker::kMaxDropout;
    };
    if (!tracker_placed && !told) {
      tracker_ = trial;
      ++rejected_;
      return rule_error(ErrorCode::malformed_packet, 28,
                        "sequence number jump not yet confirmed by a following packet");
    }
    take_place(told && (!tracker_placed || far(*told, tracked)) ? *told : tracked);
    const auto body = d.subspan(ad_bytes);
    out.payload.assign(body.begin(), body.end());
    return out;
  }
  for (std::size_t i = 0; i < n_places; ++i)
    if (decrypt_at(*key_, ssrc_, places[i], d, tag_bytes, out.payload, ad_bytes)) {
      take_place(places[i]);
      return out;
    }
  ++rejected_;
  ++auth_failures_;
  return rule_error(ErrorCode::auth_failed, 27, "authentication tag does not verify");
}

}  // namespace mbasic::protocol
