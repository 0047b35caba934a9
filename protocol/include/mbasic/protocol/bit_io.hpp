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
  void put_bit(bool bit) { put(bit ? 1u : 0u, 1); }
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
  void align() noexcept;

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
