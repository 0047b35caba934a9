#pragma once
// The few primitives the protocol takes from libsodium, written out from their RFCs for
// builds that have no libsodium (the browser viewer's WebAssembly): ChaCha20 and Poly1305
// (RFC 8439), their AEAD, and keyed BLAKE2b (RFC 7693, libsodium's crypto_generichash).
// Natively libsodium does the work; tests/protocol/portable_crypto_test.cpp checks these
// against it and against the RFCs' vectors. Plain reference code: a viewer opens ~30 small
// datagrams a second.

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

namespace mbasic::protocol::portable {

// ChaCha20 (IETF: 96-bit nonce, 32-bit block counter) XORed onto in, from block `counter`.
void chacha20_xor(std::uint8_t* out, const std::uint8_t* in, std::size_t n, const std::uint8_t nonce[12],
                  const std::uint8_t key[32], std::uint32_t counter);

class Poly1305 {
 public:
  explicit Poly1305(const std::uint8_t key[32]);
  void update(const std::uint8_t* m, std::size_t n);
  void final(std::uint8_t tag[16]);

 private:
  void block(const std::uint8_t* m, std::uint32_t hibit);
  std::array<std::uint32_t, 5> r_{}, h_{};
  std::array<std::uint32_t, 4> pad_{};
  std::array<std::uint8_t, 16> buf_{};
  std::size_t used_ = 0;
};

// BLAKE2b with an optional key (up to 64 bytes) and a digest of 1..64 bytes.
class Blake2b {
 public:
  Blake2b(const std::uint8_t* key, std::size_t key_bytes, std::size_t out_bytes);
  void update(const std::uint8_t* m, std::size_t n);
  void final(std::uint8_t* out);

 private:
  void compress(bool last);
  std::array<std::uint64_t, 8> h_{};
  std::array<std::uint64_t, 2> t_{};
  std::array<std::uint8_t, 128> buf_{};
  std::size_t used_ = 0, out_bytes_ = 0;
};

// RFC 8439 2.8 with a 16-byte tag. open returns false (out untouched past n) if the tag fails.
void aead_seal_detached(std::uint8_t* c, std::uint8_t tag[16], const std::uint8_t* m, std::size_t n,
                        const std::uint8_t* ad, std::size_t ad_bytes, const std::uint8_t nonce[12],
                        const std::uint8_t key[32]);
bool aead_open(std::uint8_t* m, const std::uint8_t* c, std::size_t n_with_tag, const std::uint8_t* ad,
               std::size_t ad_bytes, const std::uint8_t nonce[12], const std::uint8_t key[32]);

// 0 if the n bytes are equal, -1 if not; the time does not depend on where they differ.
int constant_time_compare(const std::uint8_t* a, const std::uint8_t* b, std::size_t n);

}  // namespace mbasic::protocol::portable
