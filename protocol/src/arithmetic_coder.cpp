#include "mbasic/protocol/arithmetic_coder.hpp"

namespace mbasic::protocol {
bool ArithmeticDecoder::termination_matches() const noexcept {
  // The encoder's finish() wrote b then (pending + 1) times !b, ending at end_bit_position().
  const std::size_t end = end_bit_position();
  const std::size_t count = pending_ + 2;
  if (end > in_.size_bits() || count > end) return false;
  const unsigned b = low_ < arithmetic_detail::kQuarter ? 0u : 1u;
  for (std::size_t i = 0; i < count; ++i)
    if (in_.bit_at(end - count + i) != (i == 0 ? b : 1u - b)) return false;
  return true;
}

}  // namespace mbasic::protocol
