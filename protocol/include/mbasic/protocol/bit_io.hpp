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

// Writes into a fixed buffer of kCapacity bytes (no allocation per bit: the arithmetic coder
// emits bit by bit on the hot path). Writing past the capacity sets overflowed() and drops
// the bits; the frame encoder checks it.
class BitWriter {
 public:
  static constexpr std::size_t kCapacity = 2048;

  // Appends the low `bits` bits of value (bits in 0..32), most significant first.
  void put(std::uint32_t value, unsigned bits);
  void put_bit(unsigned bit) {
    const std::size_t byte = bits_ >> 3;
    if (byte >= kCapacity) {
      overflowed_ = true;
      return;
    }
    if ((bits_ & 7) == 0) buf_[byte] = 0;
    buf_[byte] = static_cast<std::uint8_t>(buf_[byte] | ((bit & 1u) << (7 - (bits_ & 7))));
    ++bits_;
  }
  // Pads with zero bits to the next byte boundary.
  void align();
  std::size_t bit_count() const noexcept { return bits_; }
  bool overflowed() const noexcept { return overflowed_; }
  // The bytes so far; the last byte is zero-padded.
  std::span<const std::uint8_t> bytes() const noexcept { return {buf_.data(), (bits_ + 7) >> 3}; }
  std::vector<std::uint8_t> take() const { return {buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>((bits_ + 7) >> 3)}; }

 private:
  std::array<std::uint8_t, kCapacity> buf_;
  std::size_t bits_ = 0;
  bool overflowed_ = false;
};

class BitReader {
 public:
  explicit BitReader(std::span<const std::uint8_t> data) noexcept : data_(data) {}

  // Reads `bits` bits (0..32). Past the end: returns 0 and sets the sticky error.
  std::uint32_t get(unsigned bits) noexcept;
  bool get_bit() noexcept { return get(1) != 0; }
  // One bit, or 0 past the end without an error: the arithmetic decoder's look-ahead reads
  // up to 31 bits beyond what the encoder wrote, and the length is checked exactly after.
  unsigned get_bit_or_zero() noexcept {
    const unsigned b = pos_ < data_.size() * 8 ? (data_[pos_ >> 3] >> (7 - (pos_ & 7))) & 1u : 0u;
    ++pos_;
    return b;
  }
  void align() noexcept;
  // The bit at an absolute position (0 past the end); does not move the reader.
  unsigned bit_at(std::size_t pos) const noexcept {
    return pos < data_.size() * 8 ? (data_[pos >> 3] >> (7 - (pos & 7))) & 1u : 0u;
  }
  std::size_t size_bits() const noexcept { return data_.size() * 8; }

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
