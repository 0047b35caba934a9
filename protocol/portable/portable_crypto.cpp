#include "portable_crypto.hpp"

#include <cassert>
#include <cstring>

namespace mbasic::protocol::portable {
namespace {

std::uint32_t le32(const std::uint8_t* p) {
  return std::uint32_t{p[0]} | std::uint32_t{p[1]} << 8 | std::uint32_t{p[2]} << 16 | std::uint32_t{p[3]} << 24;
}
void put_le32(std::uint8_t* p, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
std::uint64_t le64(const std::uint8_t* p) { return std::uint64_t{le32(p)} | std::uint64_t{le32(p + 4)} << 32; }
void put_le64(std::uint8_t* p, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) p[i] = static_cast<std::uint8_t>(v >> (8 * i));
}
std::uint32_t rotl32(std::uint32_t v, int n) { return v << n | v >> (32 - n); }
std::uint64_t rotr64(std::uint64_t v, int n) { return v >> n | v << (64 - n); }

// ---- ChaCha20 (RFC 8439 2.3) ----
void quarter(std::uint32_t* x, int a, int b, int c, int d) {
  x[a] += x[b], x[d] = rotl32(x[d] ^ x[a], 16);
  x[c] += x[d], x[b] = rotl32(x[b] ^ x[c], 12);
  x[a] += x[b], x[d] = rotl32(x[d] ^ x[a], 8);
  x[c] += x[d], x[b] = rotl32(x[b] ^ x[c], 7);
}

void chacha_block(const std::uint8_t key[32], std::uint32_t counter, const std::uint8_t nonce[12],
                  std::uint8_t out[64]) {
  std::uint32_t s[16] = {0x61707865, 0x3320646e, 0x79622d32, 0x6b206574};  // "expand 32-byte k"
  for (int i = 0; i < 8; ++i) s[4 + i] = le32(key + 4 * i);
  s[12] = counter;
  for (int i = 0; i < 3; ++i) s[13 + i] = le32(nonce + 4 * i);
  std::uint32_t x[16];
  std::memcpy(x, s, sizeof x);
  for (int round = 0; round < 10; ++round) {  // 20 rounds: a column and a diagonal round each
    quarter(x, 0, 4, 8, 12), quarter(x, 1, 5, 9, 13), quarter(x, 2, 6, 10, 14), quarter(x, 3, 7, 11, 15);
    quarter(x, 0, 5, 10, 15), quarter(x, 1, 6, 11, 12), quarter(x, 2, 7, 8, 13), quarter(x, 3, 4, 9, 14);
  }
  for (int i = 0; i < 16; ++i) put_le32(out + 4 * i, x[i] + s[i]);
}

// ---- BLAKE2b (RFC 7693) ----
constexpr std::uint64_t kBlakeIv[8] = {0x6a09e667f3bcc908, 0xbb67ae8584caa73b, 0x3c6ef372fe94f82b, 0xa54ff53a5f1d36f1,
                                       0x510e527fade682d1, 0x9b05688c2b3e6c1f, 0x1f83d9abfb41bd6b, 0x5be0cd19137e2179};
constexpr std::uint8_t kSigma[12][16] = {
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15}, {14, 10, 4, 8, 9, 15, 13, 6, 1, 12, 0, 2, 11, 7, 5, 3},
    {11, 8, 12, 0, 5, 2, 15, 13, 10, 14, 3, 6, 7, 1, 9, 4}, {7, 9, 3, 1, 13, 12, 11, 14, 2, 6, 5, 10, 4, 0, 15, 8},
    {9, 0, 5, 7, 2, 4, 10, 15, 14, 1, 11, 12, 6, 8, 3, 13}, {2, 12, 6, 10, 0, 11, 8, 3, 4, 13, 7, 5, 15, 14, 1, 9},
    {12, 5, 1, 15, 14, 13, 4, 10, 0, 7, 6, 3, 9, 2, 8, 11}, {13, 11, 7, 14, 12, 1, 3, 9, 5, 0, 15, 4, 8, 6, 2, 10},
    {6, 15, 14, 9, 11, 3, 0, 8, 12, 2, 13, 7, 1, 4, 10, 5}, {10, 2, 8, 4, 7, 6, 1, 5, 15, 11, 9, 14, 3, 12, 13, 0},
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15}, {14, 10, 4, 8, 9, 15, 13, 6, 1, 12, 0, 2, 11, 7, 5, 3}};

void mix(std::uint64_t* v, int a, int b, int c, int d, std::uint64_t x, std::uint64_t y) {
  v[a] += v[b] + x, v[d] = rotr64(v[d] ^ v[a], 32);
  v[c] += v[d], v[b] = rotr64(v[b] ^ v[c], 24);
  v[a] += v[b] + y, v[d] = rotr64(v[d] ^ v[a], 16);
  v[c] += v[d], v[b] = rotr64(v[b] ^ v[c], 63);
}

}  // namespace

void chacha20_xor(std::uint8_t* out, const std::uint8_t* in, std::size_t n, const std::uint8_t nonce[12],
                  const std::uint8_t key[32], std::uint32_t counter) {
  std::uint8_t ks[64];
  for (std::size_t at = 0; at < n; at += 64, ++counter) {
    chacha_block(key, counter, nonce, ks);
    const std::size_t m = n - at < 64 ? n - at : 64;
    for (std::size_t i = 0; i < m; ++i) out[at + i] = static_cast<std::uint8_t>((in ? in[at + i] : 0) ^ ks[i]);
  }
  std::memset(ks, 0, sizeof ks);
}

// ---- Poly1305 (RFC 8439 2.5), in five 26-bit limbs so every product fits 64 bits ----
Poly1305::Poly1305(const std::uint8_t key[32]) {
  r_[0] = le32(key + 0) & 0x3ffffff;
  r_[1] = (le32(key + 3) >> 2) & 0x3ffff03;
  r_[2] = (le32(key + 6) >> 4) & 0x3ffc0ff;
  r_[3] = (le32(key + 9) >> 6) & 0x3f03fff;
  r_[4] = (le32(key + 12) >> 8) & 0x00fffff;
  for (int i = 0; i < 4; ++i) pad_[i] = le32(key + 16 + 4 * i);
}

void Poly1305::block(const std::uint8_t* m, std::uint32_t hibit) {
  constexpr std::uint32_t kMask = 0x3ffffff;
  const std::uint64_t r0 = r_[0], r1 = r_[1], r2 = r_[2], r3 = r_[3], r4 = r_[4];
  const std::uint64_t s1 = r1 * 5, s2 = r2 * 5, s3 = r3 * 5, s4 = r4 * 5;
  std::uint64_t h0 = h_[0] + (le32(m + 0) & kMask), h1 = h_[1] + ((le32(m + 3) >> 2) & kMask),
                h2 = h_[2] + ((le32(m + 6) >> 4) & kMask), h3 = h_[3] + ((le32(m + 9) >> 6) & kMask),
                h4 = h_[4] + ((le32(m + 12) >> 8) | hibit);
  std::uint64_t d0 = h0 * r0 + h1 * s4 + h2 * s3 + h3 * s2 + h4 * s1;
  std::uint64_t d1 = h0 * r1 + h1 * r0 + h2 * s4 + h3 * s3 + h4 * s2;
  std::uint64_t d2 = h0 * r2 + h1 * r1 + h2 * r0 + h3 * s4 + h4 * s3;
  std::uint64_t d3 = h0 * r3 + h1 * r2 + h2 * r1 + h3 * r0 + h4 * s4;
  std::uint64_t d4 = h0 * r4 + h1 * r3 + h2 * r2 + h3 * r1 + h4 * r0;
  std::uint64_t c = d0 >> 26;
  h0 = d0 & kMask, d1 += c, c = d1 >> 26;
  h1 = d1 & kMask, d2 += c, c = d2 >> 26;
  h2 = d2 & kMask, d3 += c, c = d3 >> 26;
  h3 = d3 & kMask, d4 += c, c = d4 >> 26;
  h4 = d4 & kMask, h0 += c * 5, c = h0 >> 26;
  h0 &= kMask, h1 += c;
  h_ = {static_cast<std::uint32_t>(h0), static_cast<std::uint32_t>(h1), static_cast<std::uint32_t>(h2),
        static_cast<std::uint32_t>(h3), static_cast<std::uint32_t>(h4)};
}

void Poly1305::update(const std::uint8_t* m, std::size_t n) {
  if (n == 0) return;  // m may be null then
  if (used_ > 0) {
    const std::size_t take = n < 16 - used_ ? n : 16 - used_;
    std::memcpy(buf_.data() + used_, m, take);
    used_ += take, m += take, n -= take;
    if (used_ < 16) return;
    block(buf_.data(), 1u << 24);
    used_ = 0;
  }
  for (; n >= 16; m += 16, n -= 16) block(m, 1u << 24);
  if (n > 0) std::memcpy(buf_.data(), m, n), used_ = n;
}

void Poly1305::final(std::uint8_t tag[16]) {
  if (used_ > 0) {  // the last partial block: a 1 byte after it, zeros to 16, no high bit
    buf_[used_] = 1;
    std::memset(buf_.data() + used_ + 1, 0, 16 - used_ - 1);
    block(buf_.data(), 0);
  }
  constexpr std::uint32_t kMask = 0x3ffffff;
  std::uint32_t h0 = h_[0], h1 = h_[1], h2 = h_[2], h3 = h_[3], h4 = h_[4];
  std::uint32_t c = h1 >> 26;
  h1 &= kMask, h2 += c, c = h2 >> 26;
  h2 &= kMask, h3 += c, c = h3 >> 26;
  h3 &= kMask, h4 += c, c = h4 >> 26;
  h4 &= kMask, h0 += c * 5, c = h0 >> 26;
  h0 &= kMask, h1 += c;
  // h - p = h + 5 - 2^130: taken when it does not go negative, in constant time.
  std::uint32_t g0 = h0 + 5;
  c = g0 >> 26, g0 &= kMask;
  std::uint32_t g1 = h1 + c;
  c = g1 >> 26, g1 &= kMask;
  std::uint32_t g2 = h2 + c;
  c = g2 >> 26, g2 &= kMask;
  std::uint32_t g3 = h3 + c;
  c = g3 >> 26, g3 &= kMask;
  const std::uint32_t g4 = h4 + c - (1u << 26);
  const std::uint32_t keep_g = (g4 >> 31) - 1;  // all ones when g4 did not borrow
  h0 = (h0 & ~keep_g) | (g0 & keep_g);
  h1 = (h1 & ~keep_g) | (g1 & keep_g);
  h2 = (h2 & ~keep_g) | (g2 & keep_g);
  h3 = (h3 & ~keep_g) | (g3 & keep_g);
  h4 = (h4 & ~keep_g) | (g4 & keep_g);
  const std::uint32_t w0 = h0 | h1 << 26, w1 = h1 >> 6 | h2 << 20, w2 = h2 >> 12 | h3 << 14, w3 = h3 >> 18 | h4 << 8;
  std::uint64_t f = std::uint64_t{w0} + pad_[0];
  put_le32(tag + 0, static_cast<std::uint32_t>(f));
  f = std::uint64_t{w1} + pad_[1] + (f >> 32);
  put_le32(tag + 4, static_cast<std::uint32_t>(f));
  f = std::uint64_t{w2} + pad_[2] + (f >> 32);
  put_le32(tag + 8, static_cast<std::uint32_t>(f));
  f = std::uint64_t{w3} + pad_[3] + (f >> 32);
  put_le32(tag + 12, static_cast<std::uint32_t>(f));
  r_ = {}, h_ = {}, pad_ = {}, buf_ = {};
}

// ---- BLAKE2b ----
Blake2b::Blake2b(const std::uint8_t* key, std::size_t key_bytes, std::size_t out_bytes) : out_bytes_(out_bytes) {
  assert(out_bytes >= 1 && out_bytes <= 64 && key_bytes <= 64 && "Blake2b: digest 1..64 bytes, key up to 64");
  for (int i = 0; i < 8; ++i) h_[i] = kBlakeIv[i];
  h_[0] ^= 0x01010000u ^ (std::uint64_t{key_bytes} << 8) ^ out_bytes;  // fanout 1, depth 1
  if (key_bytes > 0) {  // the key, padded to a block, is the first block of data
    std::memcpy(buf_.data(), key, key_bytes);
    used_ = 128;
  }
}

void Blake2b::compress(bool last) {
  std::uint64_t m[16], v[16];
  for (int i = 0; i < 16; ++i) m[i] = le64(buf_.data() + 8 * i);
  for (int i = 0; i < 8; ++i) v[i] = h_[i], v[8 + i] = kBlakeIv[i];
  v[12] ^= t_[0], v[13] ^= t_[1];
  if (last) v[14] = ~v[14];
  for (const auto& s : kSigma) {
    mix(v, 0, 4, 8, 12, m[s[0]], m[s[1]]), mix(v, 1, 5, 9, 13, m[s[2]], m[s[3]]);
    mix(v, 2, 6, 10, 14, m[s[4]], m[s[5]]), mix(v, 3, 7, 11, 15, m[s[6]], m[s[7]]);
    mix(v, 0, 5, 10, 15, m[s[8]], m[s[9]]), mix(v, 1, 6, 11, 12, m[s[10]], m[s[11]]);
    mix(v, 2, 7, 8, 13, m[s[12]], m[s[13]]), mix(v, 3, 4, 9, 14, m[s[14]], m[s[15]]);
  }
  for (int i = 0; i < 8; ++i) h_[i] ^= v[i] ^ v[8 + i];
}

void Blake2b::update(const std::uint8_t* m, std::size_t n) {
  while (n > 0) {
    if (used_ == 128) {  // a full buffer is compressed only once more data follows it: the last block is flagged
      t_[0] += 128;
      if (t_[0] < 128) ++t_[1];
      compress(false);
      used_ = 0;
    }
    const std::size_t take = n < 128 - used_ ? n : 128 - used_;
    std::memcpy(buf_.data() + used_, m, take);
    used_ += take, m += take, n -= take;
  }
}

void Blake2b::final(std::uint8_t* out) {
  t_[0] += used_;
  if (t_[0] < used_) ++t_[1];
  std::memset(buf_.data() + used_, 0, 128 - used_);
  compress(true);
  std::uint8_t full[64];
  for (int i = 0; i < 8; ++i) put_le64(full + 8 * i, h_[i]);
  std::memcpy(out, full, out_bytes_);
  std::memset(full, 0, sizeof full);
  h_ = {}, buf_ = {};
}

// ---- The AEAD (RFC 8439 2.8) ----
namespace {
void aead_tag(std::uint8_t tag[16], const std::uint8_t* c, std::size_t n, const std::uint8_t* ad, std::size_t ad_bytes,
              const std::uint8_t nonce[12], const std::uint8_t key[32]) {
  std::uint8_t block0[64];
  chacha20_xor(block0, nullptr, sizeof block0, nonce, key, 0);
  Poly1305 mac(block0);
  static constexpr std::uint8_t kZeros[16] = {};
  mac.update(ad, ad_bytes);
  mac.update(kZeros, (16 - ad_bytes % 16) % 16);
  mac.update(c, n);
  mac.update(kZeros, (16 - n % 16) % 16);
  std::uint8_t lengths[16];
  put_le64(lengths, ad_bytes);
  put_le64(lengths + 8, n);
  mac.update(lengths, sizeof lengths);
  mac.final(tag);
  std::memset(block0, 0, sizeof block0);
}
}  // namespace

void aead_seal_detached(std::uint8_t* c, std::uint8_t tag[16], const std::uint8_t* m, std::size_t n,
                        const std::uint8_t* ad, std::size_t ad_bytes, const std::uint8_t nonce[12],
                        const std::uint8_t key[32]) {
  chacha20_xor(c, m, n, nonce, key, 1);
  aead_tag(tag, c, n, ad, ad_bytes, nonce, key);
}

bool aead_open(std::uint8_t* m, const std::uint8_t* c, std::size_t n_with_tag, const std::uint8_t* ad,
               std::size_t ad_bytes, const std::uint8_t nonce[12], const std::uint8_t key[32]) {
  if (n_with_tag < 16) return false;
  const std::size_t n = n_with_tag - 16;
  std::uint8_t expected[16];
  aead_tag(expected, c, n, ad, ad_bytes, nonce, key);
  if (constant_time_compare(expected, c + n, 16) != 0) return false;
  chacha20_xor(m, c, n, nonce, key, 1);
  return true;
}

int constant_time_compare(const std::uint8_t* a, const std::uint8_t* b, std::size_t n) {
  std::uint8_t d = 0;
  for (std::size_t i = 0; i < n; ++i) d |= static_cast<std::uint8_t>(a[i] ^ b[i]);
  return d == 0 ? 0 : -1;
}

}  // namespace mbasic::protocol::portable
