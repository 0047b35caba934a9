#pragma once
// Bit-level reading and writing, MSB first. The reader never reads past its buffer: a read
// past the end returns zeros and sets a sticky error that the caller checks once, after
// parsing a whole structure (the dav1d getbits pattern).

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace mbasic::protocol {

class BitWriter {
 public:
  // Appends the low `bits` bits of value (bits in 0..32), most significant first.
  void put(std::uint32_t value, unsigned bits);
  void put_bit(unsigned bit) {
    if ((bits_ & 7) == 0) buf_.push_back(0);
    if (bit) buf_.back() |= static_cast<std::uint8_t>(0x80u >> (bits_ & 7));
    ++bits_;
  }
  void reserve_bytes(std::size_t n) { buf_.reserve(n); }
  // Pads with zero bits to the next byte boundary.
  void align();
  std::size_t bit_count() const noexcept { return bits_; }
  // The bytes so far; the last byte is zero-padded.
  const std::vector<std::uint8_t>& bytes() const noexcept { return buf_; }
  std::vector<std::uint8_t> take() { return std::move(buf_); }

 private:
  std::vector<std::uint8_t> buf_;
  std::size_t bits_ = 0;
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
