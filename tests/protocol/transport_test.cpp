#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include <unistd.h>

#include <gtest/gtest.h>
#include <sodium.h>

#include "mbasic/protocol/rtp.hpp"
#include "mbasic/protocol/secure.hpp"
#include "mbasic/transport/address.hpp"

namespace mbasic::protocol {
namespace {

using V = SequenceTracker::Verdict;

TEST(Rtp, HeaderRoundTripsAndRulesHold) {
  RtpHeader h{true, 96, 0xFFFE, 0x12345678, 0xCAFEBABE};
  auto bytes = serialize(h);
  EXPECT_EQ(bytes[0], 0x80);
  EXPECT_EQ(bytes[1], 0x80 | 96);
  auto back = parse_rtp_header(bytes);
  ASSERT_TRUE(back.ok());
  EXPECT_EQ(back->sequence, 0xFFFE);
  EXPECT_EQ(back->timestamp, 0x12345678u);
  EXPECT_EQ(back->ssrc, 0xCAFEBABEu);
  EXPECT_TRUE(back->marker);

  EXPECT_EQ(parse_rtp_header(std::span(bytes.data(), 11)).error().detail, 20);
  auto v1 = bytes;
  v1[0] = 0x40;
  EXPECT_EQ(parse_rtp_header(v1).error().detail, 21);
  auto padded = bytes;
  padded[0] |= 0x20;
  EXPECT_EQ(parse_rtp_header(padded).error().detail, 22);
  auto csrc = bytes;
  csrc[0] |= 0x01;
  EXPECT_EQ(parse_rtp_header(csrc).error().detail, 22);
  std::vector<std::uint8_t> jumbo(1201, 0);
  jumbo[0] = 0x80;
  EXPECT_EQ(parse_rtp_header(jumbo).error().detail, 20);
}

TEST(SequenceTracker, InOrderWrapAroundAndLoss) {
  SequenceTracker t(true);
  std::uint64_t ext = 0;
  EXPECT_EQ(t.update(65530, &ext), V::accepted);
  EXPECT_EQ(ext, 65530u);
  for (std::uint16_t s = 65531; s != 5; ++s) EXPECT_EQ(t.update(s, &ext), V::accepted);
  EXPECT_EQ(ext, 65536u + 4);  // wrapped once
  EXPECT_EQ(t.lost(), 0);
  EXPECT_EQ(t.update(8, &ext), V::accepted);  // 5, 6, 7 lost
  EXPECT_EQ(t.lost(), 3);
  EXPECT_EQ(t.update(6, &ext), V::late);  // 6 arrives late
  EXPECT_EQ(ext, 65536u + 6);
  EXPECT_EQ(t.lost(), 2);
  EXPECT_EQ(t.late(), 1u);
  EXPECT_EQ(t.update(6), V::duplicate);
  EXPECT_EQ(t.update(8), V::duplicate);
  EXPECT_EQ(t.duplicates(), 2u);
}

TEST(SequenceTracker, BigJumpNeedsConfirmation) {
  SequenceTracker t(true);
  t.update(100);
  t.update(101);
  EXPECT_EQ(t.update(30000), V::probation);
  EXPECT_EQ(t.update(102), V::accepted);  // the old stream goes on: jump ignored
  EXPECT_EQ(t.update(40000), V::probation);
  std::uint64_t ext = 0;
  EXPECT_EQ(t.update(40001, &ext), V::accepted);  // confirmed: resync
  EXPECT_EQ(t.resyncs(), 1u);
  // Read as a jump forward within the cycle: the sender's own extended number (its AEAD
  // nonce), not RFC 3550's fresh count; the datagrams between count as lost.
  EXPECT_EQ(ext, 40001u);
  EXPECT_EQ(t.lost(), 40001 - 100 + 1 - 4);
  EXPECT_EQ(t.update(40002, &ext), V::accepted);
  EXPECT_EQ(ext, 40002u);
}

TEST(SequenceTracker, UnconfirmedSourceWaitsForTwoInOrder) {
  SequenceTracker t;
  EXPECT_EQ(t.update(10), V::probation);
  EXPECT_EQ(t.update(11), V::accepted);
  EXPECT_EQ(t.update(12), V::accepted);
}

Key test_key(std::uint8_t fill) {
  Key k{};
  k.fill(fill);
  return k;
}

TEST(Secure, KeyFileParsing) {
  const std::string hex(64, 'a');
  auto k = parse_key_file_text("  " + hex + "\n");
  ASSERT_TRUE(k.ok());
  EXPECT_EQ((*k)[0], 0xAA);
  EXPECT_FALSE(parse_key_file_text(hex.substr(2)).ok());
  EXPECT_FALSE(parse_key_file_text(hex + "00").ok());
  EXPECT_FALSE(parse_key_file_text(std::string(63, 'a') + "g").ok());
  auto missing = load_key_file("/nonexistent/mbasic.key");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, ErrorCode::io_error);
}

// As ssh refuses an open private key: a key file its group or others may read is refused.
TEST(Secure, KeyFilesOpenToOthersAreRefused) {
  namespace fs = std::filesystem;
  const fs::path p = fs::temp_directory_path() / ("mbasic-key-test-" + std::to_string(::getpid()));
  std::ofstream(p) << std::string(64, 'b') << "\n";
  for (const auto mode : {fs::perms::owner_read | fs::perms::others_read, fs::perms::owner_read | fs::perms::group_read,
                          fs::perms::owner_all | fs::perms::group_write}) {
    fs::permissions(p, mode, fs::perm_options::replace);
    auto k = load_key_file(p.string());
    ASSERT_FALSE(k.ok());
    EXPECT_EQ(k.error().code, ErrorCode::invalid_argument);
    EXPECT_NE(k.error().message.find("chmod 600"), std::string::npos) << k.error().message;
  }
  for (const auto mode : {fs::perms::owner_read | fs::perms::owner_write, fs::perms::owner_read}) {
    fs::permissions(p, mode, fs::perm_options::replace);
    EXPECT_TRUE(load_key_file(p.string()).ok());
  }
  fs::remove(p);
}

// The daemons' key and policy together (transport::load_session_key, what both daemons call):
// a key file that does not load is refused; without a key only a loopback peer is allowed.
TEST(Secure, ASessionKeyIsLoadedThenThePolicyChecked) {
  namespace fs = std::filesystem;
  const auto lan = transport::parse_endpoint("192.0.2.7:5005").value();
  const auto loopback = transport::parse_endpoint("127.0.0.1:5005").value();
  EXPECT_FALSE(transport::load_session_key("/nonexistent/mbasic.key", loopback, false).ok());
  EXPECT_FALSE(transport::load_session_key("", lan, false).ok());
  auto none = transport::load_session_key("", loopback, false);
  ASSERT_TRUE(none.ok());
  EXPECT_FALSE(none->has_value());
  EXPECT_TRUE(transport::load_session_key("", lan, true).ok());  // --insecure
  const fs::path p = fs::temp_directory_path() / ("mbasic-session-key-" + std::to_string(::getpid()));
  std::ofstream(p) << std::string(64, 'c') << "\n";
  fs::permissions(p, fs::perms::owner_read | fs::perms::owner_write, fs::perm_options::replace);
  auto keyed = transport::load_session_key(p.string(), lan, false);
  ASSERT_TRUE(keyed.ok()) << keyed.error().message;
  ASSERT_TRUE(keyed->has_value());
  EXPECT_EQ((**keyed)[0], 0xCC);
  fs::remove(p);
}

TEST(Secure, DerivedKeysDependOnEveryInput) {
  const Key psk = test_key(7);
  SessionNonce a{}, b{};
  b[0] = 1;
  const Key k1 = derive_media_key(psk, a, 1);
  EXPECT_NE(k1, derive_media_key(psk, b, 1));
  EXPECT_NE(k1, derive_media_key(psk, a, 2));
  EXPECT_NE(k1, derive_media_key(test_key(8), a, 1));
  EXPECT_EQ(k1, derive_media_key(psk, a, 1));
  EXPECT_NE(random_session_nonce(), random_session_nonce());
}

TEST(Secure, SealedPacketsOpenAndEveryForgeryIsRejectedWithStateUnchanged) {
  const Key key = test_key(3);
  const std::uint32_t ssrc = 0x11223344;
  PacketSealer sealer(key, ssrc, 65500);
  PacketOpener opener(key, ssrc);
  const std::vector<std::uint8_t> payload = {1, 2, 3, 4, 5, 6, 7};
  std::vector<std::vector<std::uint8_t>> sent;
  for (int i = 0; i < 100; ++i) {
    auto d = sealer.seal(payload, 3000u * i, i % 30 == 0);
    ASSERT_TRUE(d.ok());
    EXPECT_EQ(d->size(), 12 + payload.size() + 16);
    sent.push_back(*d);
  }
  for (int i = 0; i < 50; ++i) {
    auto p = opener.open(sent[i]);
    ASSERT_TRUE(p.ok()) << p.error().message;
    EXPECT_EQ(p->payload, payload);
    EXPECT_EQ(p->extended_sequence, 65500u + i);
  }
  const auto received = opener.sequence().received();
  auto expect_rejected = [&](const std::vector<std::uint8_t>& d, ErrorCode code, int rule) {
    auto r = opener.open(d);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, code) << r.error().message;
    EXPECT_EQ(r.error().detail, rule) << r.error().message;
    EXPECT_EQ(opener.sequence().received(), received);
  };
  // Replayed.
  expect_rejected(sent[49], ErrorCode::replayed, 26);
  expect_rejected(sent[10], ErrorCode::replayed, 26);
  // Forged: any flipped bit in header, ciphertext or tag.
  for (std::size_t byte : {1u, 3u, 7u, 12u, 15u, 20u, 34u}) {
    auto forged = sent[50];
    forged[byte] ^= 0x04;
    auto r = opener.open(forged);
    ASSERT_FALSE(r.ok()) << byte;
    EXPECT_EQ(opener.sequence().received(), received);
  }
  // Wrong key.
  PacketSealer intruder(test_key(4), ssrc, 14);  // = 65550 mod 65536, the next number
  expect_rejected(intruder.seal(payload, 0, false).value(), ErrorCode::auth_failed, 27);
  // Foreign SSRC.
  PacketSealer other(key, ssrc + 1, 14);
  expect_rejected(other.seal(payload, 0, false).value(), ErrorCode::malformed_packet, 23);
  // Truncated below the tag.
  expect_rejected(std::vector<std::uint8_t>(sent[50].begin(), sent[50].begin() + 20), ErrorCode::malformed_packet, 25);
  // The genuine packet still opens after all that: nothing was consumed by the forgeries.
  auto ok = opener.open(sent[50]);
  ASSERT_TRUE(ok.ok()) << ok.error().message;
  // The flips in timestamp, ciphertext and tag fail the tag; those in the payload type or
  // sequence number fail earlier rules. The wrong key fails the tag too.
  EXPECT_GE(opener.auth_failures(), 1u + 5u);
  EXPECT_GE(opener.replays(), 2u);
}

// The tag computed apart (for truncated tags) is libsodium's, over lengths around the
// 16-byte padding.
TEST(Secure, TheTagComputedApartIsTheAeadsOwn) {
  const Key key = test_key(5);
  for (std::size_t n : {0u, 1u, 15u, 16u, 17u, 40u, 100u}) {
    // One byte more than used, so even an empty message has an address (libsodium's are nonnull).
    std::vector<std::uint8_t> plain(n + 1), cipher(n + 1), header(12);
    for (std::size_t i = 0; i < n; ++i) plain[i] = static_cast<std::uint8_t>(i * 7 + 1);
    for (std::size_t i = 0; i < header.size(); ++i) header[i] = static_cast<std::uint8_t>(0x80 + i);
    const auto nonce = media_nonce(0xABCD, 1000 + n);
    std::array<std::uint8_t, kTagBytes> tag{};
    unsigned long long tag_len = 0;
    crypto_aead_chacha20poly1305_ietf_encrypt_detached(cipher.data(), tag.data(), &tag_len, plain.data(), n,
                                                       header.data(), header.size(), nullptr, nonce.data(), key.data());
    EXPECT_EQ(aead_tag(key, nonce, header, std::span<const std::uint8_t>(cipher).first(n)), tag) << n;
  }
}

// An 80-bit tag (--tag-bits 80): 6 bytes shorter, and every forgery still refused.
TEST(Secure, ShortTagsOpenAndEveryForgeryIsRejected) {
  const Key key = test_key(6);
  const std::uint32_t ssrc = 0x5566;
  PacketSealer sealer(key, ssrc, 700, kDefaultPayloadType, kShortTagBytes);
  PacketOpener opener(key, ssrc, kDefaultPayloadType, kShortTagBytes);
  const std::vector<std::uint8_t> payload = {9, 8, 7, 6, 5, 4, 3, 2, 1, 0, 11, 12, 13, 14, 15, 16, 17};
  std::vector<std::vector<std::uint8_t>> sent;
  for (int i = 0; i < 20; ++i) sent.push_back(sealer.seal(payload, 3000u * i, i == 0).value());
  EXPECT_EQ(sent[0].size(), 12 + payload.size() + 10);
  for (int i = 0; i < 10; ++i) {
    auto p = opener.open(sent[i]);
    ASSERT_TRUE(p.ok()) << p.error().message;
    EXPECT_EQ(p->payload, payload);
  }
  const auto received = opener.sequence().received();
  for (std::size_t byte = 0; byte < sent[10].size(); ++byte) {
    auto forged = sent[10];
    forged[byte] ^= 0x10;
    EXPECT_FALSE(opener.open(forged).ok()) << byte;
  }
  EXPECT_EQ(opener.sequence().received(), received);
  // A full-tag opener reads the short tag as 6 bytes of payload short of a tag: refused.
  PacketOpener full(key, ssrc);
  EXPECT_EQ(full.open(sent[11]).error().detail, 27);
  // The other way round too, and a datagram shorter than the short tag.
  PacketSealer long_tags(key, ssrc, 712);
  EXPECT_EQ(opener.open(long_tags.seal(payload, 0, false).value()).error().detail, 27);
  EXPECT_EQ(opener.open(std::vector<std::uint8_t>(sent[12].begin(), sent[12].begin() + 21)).error().detail, 25);
  EXPECT_TRUE(opener.open(sent[10]).ok());
}

TEST(Secure, ReorderedPacketsInsideTheWindowOpenOnce) {
  const Key key = test_key(9);
  PacketSealer sealer(key, 5, 10);
  PacketOpener opener(key, 5);
  std::vector<std::vector<std::uint8_t>> sent;
  for (int i = 0; i < 200; ++i)
    sent.push_back(sealer.seal(std::vector<std::uint8_t>{std::uint8_t(i)}, 0, false).value());
  std::mt19937 rng(1);
  // Shuffle within blocks of 16: every packet inside the 64-packet window.
  for (std::size_t b = 0; b < sent.size(); b += 16)
    std::shuffle(sent.begin() + b, sent.begin() + std::min(b + 16, sent.size()), rng);
  int opened = 0;
  for (const auto& d : sent) {
    auto r = opener.open(d);
    opened += r.ok();
    if (!r.ok()) ADD_FAILURE() << r.error().message;
  }
  for (const auto& d : sent) EXPECT_FALSE(opener.open(d).ok());
  EXPECT_EQ(opened, 200);
  EXPECT_EQ(opener.sequence().lost(), 0);
}

TEST(Secure, InsecureModeCarriesThePayloadInClear) {
  PacketSealer sealer(std::nullopt, 1, 0);
  PacketOpener opener(std::nullopt, 1);
  auto d = sealer.seal(std::vector<std::uint8_t>{9, 8, 7}, 0, true).value();
  EXPECT_EQ(d.size(), 15u);
  auto p = opener.open(d);
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->payload, (std::vector<std::uint8_t>{9, 8, 7}));
  EXPECT_FALSE(opener.open(d).ok());  // replay protection holds without a key too
}

TEST(Secure, OversizedPayloadsAreRefusedBySealer) {
  PacketSealer sealer(test_key(1), 1, 0);
  EXPECT_FALSE(sealer.seal(std::vector<std::uint8_t>(1200 - 12 - 16 + 1), 0, false).ok());
  EXPECT_TRUE(sealer.seal(std::vector<std::uint8_t>(1200 - 12 - 16), 0, false).ok());
}

}  // namespace
}  // namespace mbasic::protocol
