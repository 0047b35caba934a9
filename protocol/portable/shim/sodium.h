#pragma once
// The browser build's libsodium: the calls protocol/ makes, on protocol/portable/portable_crypto
// (RFC 8439, RFC 7693; tested against libsodium natively). Only the WebAssembly build puts
// this folder on its include path.
#include <sys/random.h>

#include <cstdint>
#include <cstring>
#include <optional>

#include "portable_crypto.hpp"

inline int sodium_init() { return 0; }
inline void randombytes_buf(void* buf, std::size_t n) {
  auto* p = static_cast<unsigned char*>(buf);
  for (std::size_t at = 0; at < n; at += 256)  // getentropy gives at most 256 bytes a call
    if (getentropy(p + at, n - at < 256 ? n - at : 256) != 0) __builtin_trap();
}
inline std::uint32_t randombytes_random() {
  std::uint32_t v = 0;
  randombytes_buf(&v, sizeof v);
  return v;
}
inline int sodium_memcmp(const void* a, const void* b, std::size_t n) {
  return mbasic::protocol::portable::constant_time_compare(static_cast<const std::uint8_t*>(a),
                                                           static_cast<const std::uint8_t*>(b), n);
}
inline void sodium_memzero(void* p, std::size_t n) {
  volatile auto* v = static_cast<volatile unsigned char*>(p);
  while (n--) *v++ = 0;
}

struct crypto_generichash_state {
  std::optional<mbasic::protocol::portable::Blake2b> h;
};
inline int crypto_generichash_init(crypto_generichash_state* s, const unsigned char* key, std::size_t key_bytes,
                                   std::size_t out_bytes) {
  s->h.emplace(key, key_bytes, out_bytes);
  return 0;
}
inline int crypto_generichash_update(crypto_generichash_state* s, const unsigned char* m, unsigned long long n) {
  s->h->update(m, static_cast<std::size_t>(n));
  return 0;
}
inline int crypto_generichash_final(crypto_generichash_state* s, unsigned char* out, std::size_t) {
  s->h->final(out);
  return 0;
}

struct crypto_onetimeauth_poly1305_state {
  std::optional<mbasic::protocol::portable::Poly1305> mac;
};
inline int crypto_onetimeauth_poly1305_init(crypto_onetimeauth_poly1305_state* s, const unsigned char* key) {
  s->mac.emplace(key);
  return 0;
}
inline int crypto_onetimeauth_poly1305_update(crypto_onetimeauth_poly1305_state* s, const unsigned char* m,
                                              unsigned long long n) {
  s->mac->update(m, static_cast<std::size_t>(n));
  return 0;
}
inline int crypto_onetimeauth_poly1305_final(crypto_onetimeauth_poly1305_state* s, unsigned char* out) {
  s->mac->final(out);
  return 0;
}

inline int crypto_stream_chacha20_ietf(unsigned char* c, unsigned long long n, const unsigned char* nonce,
                                       const unsigned char* key) {
  mbasic::protocol::portable::chacha20_xor(c, nullptr, static_cast<std::size_t>(n), nonce, key, 0);
  return 0;
}
inline int crypto_stream_chacha20_ietf_xor_ic(unsigned char* c, const unsigned char* m, unsigned long long n,
                                              const unsigned char* nonce, std::uint32_t counter,
                                              const unsigned char* key) {
  mbasic::protocol::portable::chacha20_xor(c, m, static_cast<std::size_t>(n), nonce, key, counter);
  return 0;
}
inline int crypto_aead_chacha20poly1305_ietf_decrypt(unsigned char* m, unsigned long long* m_bytes, unsigned char*,
                                                     const unsigned char* c, unsigned long long c_bytes,
                                                     const unsigned char* ad, unsigned long long ad_bytes,
                                                     const unsigned char* nonce, const unsigned char* key) {
  if (!mbasic::protocol::portable::aead_open(m, c, static_cast<std::size_t>(c_bytes), ad,
                                             static_cast<std::size_t>(ad_bytes), nonce, key))
    return -1;
  if (m_bytes) *m_bytes = c_bytes - 16;
  return 0;
}
inline int crypto_aead_chacha20poly1305_ietf_encrypt_detached(unsigned char* c, unsigned char* mac,
                                                              unsigned long long* mac_bytes, const unsigned char* m,
                                                              unsigned long long m_bytes, const unsigned char* ad,
                                                              unsigned long long ad_bytes, const unsigned char*,
                                                              const unsigned char* nonce, const unsigned char* key) {
  mbasic::protocol::portable::aead_seal_detached(c, mac, m, static_cast<std::size_t>(m_bytes), ad,
                                                 static_cast<std::size_t>(ad_bytes), nonce, key);
  if (mac_bytes) *mac_bytes = 16;
  return 0;
}
