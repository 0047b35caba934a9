#pragma once
// Bit-level reading and writing, MSB first. The reader never reads past its buffer: a read
// past the end returns zeros and sets a sticky error that the caller checks once, after
// parsing a whole structure (the dav1d getbits pattern).

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace mbasic::protocol {

// Writes into a fixed buffer of kCapacity bytes through a 64-bit accumulator (no allocation
// and no per-bit work: the arithmetic coder emits on the hot path). Writing past the
// capacity sets overflowed() and drops the bits; the frame encoder checks it.
class BitWriter {
 public:
  static constexpr std::size_t kCapacity = 2048;

  // Appends the low `bits` bits of value (bits in 0..32), most significant first.
  void put(std::uint32_t value, unsigned bits) {
    if (bits == 0) return;
    const std::uint64_t v = std::uint64_t{value} & ((std::uint64_t{1} << bits) - 1);
    acc_ |= v << (64 - acc_bits_ - bits);  // acc_bits_ < 32 here, so this fits
    acc_bits_ += bits;
    bits_ += bits;
    if (acc_bits_ >= 32) {
      if (flushed_ + 4 > kCapacity) {
        overflowed_ = true;
        acc_ = 0;
        acc_bits_ = 0;
        return;
      }
      for (int i = 0; i < 4; ++i) buf_[flushed_++] = static_cast<std::uint8_t>(acc_ >> (56 - 8 * i));
      acc_ <<= 32;
      acc_bits_ -= 32;
    }
  }
  void put_bit(unsigned bit) { put(bit & 1u, 1); }
  // The low `bits` bits of value (bits in 0..64), most significant first.
  void put64(std::uint64_t value, unsigned bits) {
    if (bits > 32) put(static_cast<std::uint32_t>(value >> 32), bits - 32);
    put(static_cast<std::uint32_t>(value), bits > 32 ? 32 : bits);
  }
  // Appends `count` copies of bit.
  void put_run(unsigned bit, std::size_t count) {
    for (; count >= 32; count -= 32) put(bit ? 0xFFFFFFFFu : 0u, 32);
    put(bit ? 0xFFFFFFFFu : 0u, static_cast<unsigned>(count));
  }
  // Pads with zero bits to the next byte boundary.
  void align() { put(0, static_cast<unsigned>((8 - (bits_ & 7)) & 7)); }
  std::size_t bit_count() const noexcept { return bits_; }
  bool overflowed() const noexcept { return overflowed_; }
  // The bytes so far; the last byte is zero-padded.
  std::span<const std::uint8_t> bytes() {
    finalize();
    return {buf_.data(), (bits_ + 7) >> 3};
  }
  std::vector<std::uint8_t> take() {
    const auto b = bytes();
    return {b.begin(), b.end()};
  }

 private:
  // Copies the accumulator's pending bytes out without consuming them.
  void finalize() {
    const std::size_t n = (acc_bits_ + 7) >> 3;
    if (flushed_ + n > kCapacity) {
      overflowed_ = true;
      return;
    }
    for (std::size_t i = 0; i < n; ++i) buf_[flushed_ + i] = static_cast<std::uint8_t>(acc_ >> (56 - 8 * i));
  }
  std::array<std::uint8_t, kCapacity> buf_;
  std::size_t flushed_ = 0;  // whole bytes written to buf_
  std::uint64_t acc_ = 0;    // pending bits, left-aligned
  unsigned acc_bits_ = 0;
  std::size_t bits_ = 0;
  bool overflowed_ = false;
};

class BitReader {
 public:
  explicit BitReader(std::span<const std::uint8_t> data) noexcept : data_(data) {}

  // Reads `bits` bits (0..32). Past the end: returns 0 and sets the sticky error.
  std::uint32_t get(unsigned bits) noexcept;
  bool get_bit() noexcept { return get(1) != 0; }
  // bits in 0..64.
  std::uint64_t get64(unsigned bits) noexcept {
    const std::uint64_t high = bits > 32 ? get(bits - 32) : 0;
    return (high << 32) | get(bits > 32 ? 32 : bits);
  }
  void align() noexcept;
  // Moves to an absolute bit position (past the end: the sticky error).
  void seek(std::size_t pos) noexcept {
    if (pos > data_.size() * 8) error_ = true;
    else pos_ = pos;
  }
  // The bit at an absolute position (0 past the end); does not move the reader.
  unsigned bit_at(std::size_t pos) const noexcept {
    return pos < data_.size() * 8 ? (data_[pos >> 3] >> (7 - (pos & 7))) & 1u : 0u;
  }
  std::size_t size_bits() const noexcept { return data_.size() * 8; }
  std::uint8_t byte_at(std::size_t i) const noexcept { return data_[i]; }

  bool error() const noexcept { return error_; }
  std::size_t bit_position() const noexcept { return pos_; }
  std::size_t bits_left() const noexcept { return error_ ? 0 : data_.size() * 8 - pos_; }
  // The unread bytes after align(); used to hand the rest of a payload to the entropy decoder.
  std::span<const std::uint8_t> rest_bytes() const noexcept;

 private:
  std::span<const std::uint8_t> data_;
  std::size_t pos_ = 0;
  bool error_ = false;
};

}  // namespace mbasic::protocol
