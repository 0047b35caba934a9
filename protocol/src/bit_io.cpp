#include "mbasic/protocol/bit_io.hpp"

#include <cassert>

namespace mbasic::protocol {

std::uint32_t BitReader::get(unsigned bits) noexcept {
  assert(bits <= 32 && "BitReader::get(): at most 32 bits");
  if (error_ || pos_ + bits > data_.size() * 8) {
    error_ = true;
    return 0;
  }
  std::uint32_t v = 0;
  for (unsigned i = 0; i < bits; ++i, ++pos_)
    v = (v << 1) | ((data_[pos_ >> 3] >> (7 - (pos_ & 7))) & 1u);
  return v;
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
