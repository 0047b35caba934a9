#include "mbasic/protocol/bit_io.hpp"

#include <cassert>

namespace mbasic::protocol {

std::uint32_t BitReader::get(unsigned bits) noexcept {
  assert(bits <= 32 && "BitReader::get(): at most 32 bits");
  if (error_ || pos_ + bits > data_.size() * 8) {
    error_ = true;
    return 0;
  }
  // Whole bytes into a 64-bit window: offset (<= 7) + bits (<= 32) fit in 5 bytes.
  const std::size_t first = pos_ >> 3;
  const std::size_t last = (pos_ + bits + 7) >> 3;  // one past the last byte needed
  std::uint64_t window = 0;
  for (std::size_t i = first; i < first + 5; ++i) window = (window << 8) | (i < last ? data_[i] : 0u);
  const unsigned offset = pos_ & 7;
  pos_ += bits;
  if (bits == 0) return 0;
  return static_cast<std::uint32_t>((window >> (40 - offset - bits)) & ((std::uint64_t{1} << bits) - 1));
}

void BitReader::align() noexcept {
  const std::size_t aligned = (pos_ + 7) & ~std::size_t{7};
  if (aligned > data_.size() * 8) {
    error_ = true;
    return;
  }
  pos_ = aligned;
}

std::span<const std::uint8_t> BitReader::rest_bytes() const noexcept {
  if (error_) return {};
  const std::size_t byte = (pos_ + 7) >> 3;
  return byte >= data_.size() ? std::span<const std::uint8_t>{} : data_.subspan(byte);
}

}  // namespace mbasic::protocol
