// The portable primitives (the browser viewer's, protocol/portable/portable_crypto.hpp) against
// libsodium on random inputs of every awkward length, and against the RFCs' own vectors.
#include "portable_crypto.hpp"

#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <sodium.h>

namespace mbasic::protocol::portable {
namespace {

std::vector<std::uint8_t> random_bytes(std::mt19937& rng, std::size_t n) {
  std::vector<std::uint8_t> v(n);
  for (auto& b : v) b = static_cast<std::uint8_t>(rng());
  return v;
}

std::vector<std::uint8_t> from_hex(const std::string& hex) {
  std::vector<std::uint8_t> v;
  for (std::size_t i = 0; i + 1 < hex.size(); i += 2)
    v.push_back(static_cast<std::uint8_t>(std::stoul(hex.substr(i, 2), nullptr, 16)));
  return v;
}

// libsodium's arguments are declared nonnull: an empty vector's data() may be null.
const std::uint8_t* nonnull(const std::vector<std::uint8_t>& v) {
  static const std::uint8_t kNone = 0;
  return v.empty() ? &kNone : v.data();
}
std::uint8_t* nonnull(std::vector<std::uint8_t>& v) {
  static std::uint8_t none = 0;
  return v.empty() ? &none : v.data();
}

// The lengths where block and buffer logic goes wrong: around 16, 64 and 128.
const std::vector<std::size_t> kLengths = {0,  1,   15,  16,  17,  31,  32,  63,   64,
                                           65, 127, 128, 129, 255, 256, 257, 1000, 1200};

TEST(PortableCrypto, ChaCha20MatchesLibsodiumFromAnyCounter) {
  ASSERT_GE(sodium_init(), 0);
  std::mt19937 rng(1);
  for (std::size_t n : kLengths)
    for (std::uint32_t counter : {0u, 1u, 7u, 0xffffff00u}) {  // (libsodium refuses to run the counter past 2^32)
      const auto key = random_bytes(rng, 32), nonce = random_bytes(rng, 12), m = random_bytes(rng, n);
      std::vector<std::uint8_t> ours(n), theirs(n);
      chacha20_xor(ours.data(), m.data(), n, nonce.data(), key.data(), counter);
      crypto_stream_chacha20_ietf_xor_ic(nonnull(theirs), nonnull(m), n, nonce.data(), counter, key.data());
      EXPECT_EQ(ours, theirs) << "n " << n << " counter " << counter;
    }
}

TEST(PortableCrypto, Poly1305MatchesLibsodiumInAnyPieces) {
  std::mt19937 rng(2);
  for (std::size_t n : kLengths)
    for (int trial = 0; trial < 4; ++trial) {
      const auto key = random_bytes(rng, 32), m = random_bytes(rng, n);
      Poly1305 mac(key.data());
      for (std::size_t at = 0; at < n;) {  // random pieces, across block edges
        const std::size_t piece = std::min<std::size_t>(n - at, rng() % 40);
        mac.update(m.data() + at, piece);
        at += piece;
      }
      std::array<std::uint8_t, 16> ours{}, theirs{};
      mac.final(ours.data());
      crypto_onetimeauth_poly1305(theirs.data(), nonnull(m), n, key.data());
      EXPECT_EQ(ours, theirs) << "n " << n;
    }
  // All-ones keys and messages: the carries and the final reduction at their limits.
  std::vector<std::uint8_t> ones(64, 0xff), key(32, 0xff);
  std::array<std::uint8_t, 16> ours{}, theirs{};
  Poly1305 mac(key.data());
  mac.update(ones.data(), ones.size());
  mac.final(ours.data());
  crypto_onetimeauth_poly1305(theirs.data(), ones.data(), ones.size(), key.data());
  EXPECT_EQ(ours, theirs);
}

TEST(PortableCrypto, Poly1305Rfc8439Vector) {  // RFC 8439 2.5.2
  const auto key = from_hex("85d6be7857556d337f4452fe42d506a80103808afb0db2fd4abff6af4149f51b");
  const std::string msg = "Cryptographic Forum Research Group";
  Poly1305 mac(key.data());
  mac.update(reinterpret_cast<const std::uint8_t*>(msg.data()), msg.size());
  std::array<std::uint8_t, 16> tag{};
  mac.final(tag.data());
  const auto want = from_hex("a8061dc1305136c6c22b8baf0c0127a9");
  EXPECT_TRUE(std::equal(tag.begin(), tag.end(), want.begin()));
}

TEST(PortableCrypto, AeadMatchesLibsodiumAndRefusesAnyChangedByte) {
  std::mt19937 rng(3);
  for (std::size_t n : kLengths)
    for (std::size_t ad_bytes : {0, 12, 21, 33}) {
      const auto key = random_bytes(rng, 32), nonce = random_bytes(rng, 12), m = random_bytes(rng, n),
                 ad = random_bytes(rng, ad_bytes);
      std::vector<std::uint8_t> c(n + 16), theirs(n + 16);
      aead_seal_detached(c.data(), c.data() + n, m.data(), n, ad.data(), ad_bytes, nonce.data(), key.data());
      unsigned long long len = 0;
      crypto_aead_chacha20poly1305_ietf_encrypt(theirs.data(), &len, nonnull(m), n, nonnull(ad), ad_bytes, nullptr,
                                                nonce.data(), key.data());
      EXPECT_EQ(c, theirs) << "n " << n << " ad " << ad_bytes;
      std::vector<std::uint8_t> back(n);
      ASSERT_TRUE(aead_open(back.data(), c.data(), c.size(), ad.data(), ad_bytes, nonce.data(), key.data()));
      EXPECT_EQ(back, m);
      auto bad = c;
      bad[rng() % bad.size()] ^= static_cast<std::uint8_t>(1u << (rng() % 8));
      EXPECT_FALSE(aead_open(back.data(), bad.data(), bad.size(), ad.data(), ad_bytes, nonce.data(), key.data()));
      if (ad_bytes > 0) {
        auto bad_ad = ad;
        bad_ad[0] ^= 1;
        EXPECT_FALSE(aead_open(back.data(), c.data(), c.size(), bad_ad.data(), ad_bytes, nonce.data(), key.data()));
      }
    }
  std::uint8_t out[1];
  const std::uint8_t short_input[15] = {};
  const std::vector<std::uint8_t> key(32), nonce(12);
  EXPECT_FALSE(aead_open(out, short_input, sizeof short_input, nullptr, 0, nonce.data(), key.data()));
}

TEST(PortableCrypto, KeyedBlake2bMatchesLibsodiumGenerichash) {
  std::mt19937 rng(4);
  for (std::size_t n : kLengths)
    for (std::size_t key_bytes : {0, 16, 32, 64})
      for (std::size_t out_bytes : {16, 32, 64}) {
        const auto key = random_bytes(rng, key_bytes), m = random_bytes(rng, n);
        Blake2b h(key.data(), key_bytes, out_bytes);
        for (std::size_t at = 0; at < n;) {
          const std::size_t piece = std::min<std::size_t>(n - at, rng() % 300);
          h.update(m.data() + at, piece);
          at += piece;
        }
        std::vector<std::uint8_t> ours(out_bytes), theirs(out_bytes);
        h.final(ours.data());
        crypto_generichash(theirs.data(), out_bytes, nonnull(m), n, key_bytes ? key.data() : nullptr, key_bytes);
        EXPECT_EQ(ours, theirs) << "n " << n << " key " << key_bytes << " out " << out_bytes;
      }
}

TEST(PortableCrypto, Blake2bRfc7693Vector) {  // RFC 7693 appendix A: BLAKE2b-512("abc")
  Blake2b h(nullptr, 0, 64);
  h.update(reinterpret_cast<const std::uint8_t*>("abc"), 3);
  std::vector<std::uint8_t> out(64);
  h.final(out.data());
  EXPECT_EQ(
      out,
      from_hex(
          "ba80a53f981c4d0d6a2797b69f12f6e94c212f14685ac4b74b12bb6fdbffa2d17d87c5392aab792dc252d5de4533cc9518d38aa8dbf1925ab92386edd4009923"));
}

TEST(PortableCrypto, ConstantTimeCompare) {
  const std::uint8_t a[4] = {1, 2, 3, 4}, b[4] = {1, 2, 3, 5};
  EXPECT_EQ(constant_time_compare(a, a, 4), 0);
  EXPECT_EQ(constant_time_compare(a, b, 4), -1);
  EXPECT_EQ(constant_time_compare(a, b, 3), 0);
}

}  // namespace
}  // namespace mbasic::protocol::portable
