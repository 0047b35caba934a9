// Fuzz target: the stream's description as an in-band viewer receives it. The first byte picks
// what the rest is: a datagram opened with no key or with the fuzzer's key (all zeros), its
// fragment assembled (twice: a fragment can complete a description); or a description's bytes.
// A parsed description must serialize back to bytes that parse again.
#include <cstdint>
#include <cstdlib>
#include <span>

#include "mbasic/protocol/description.hpp"
#include "mbasic/protocol/secure.hpp"

namespace {

void parse_and_check(std::span<const std::uint8_t> bytes) {
  using namespace mbasic::protocol;
  auto d = parse_description(bytes);
  if (d.ok() && !parse_description(serialize_description(*d)).ok()) std::abort();
  if (!d.ok() && d.error().detail == 0) std::abort();  // every refusal names its rule
  auto n = parse_neutral_frame(bytes);
  if (n.ok() && !parse_neutral_frame(serialize_neutral_frame(*n)).ok()) std::abort();
  if (!n.ok() && n.error().detail == 0) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace mbasic::protocol;
  if (size == 0) return 0;
  const auto rest = std::span(data + 1, size - 1);
  switch (data[0] % 3) {
    case 0:
      parse_and_check(rest);
      break;
    default: {
      const std::optional<Key> psk = data[0] % 3 == 2 ? std::optional<Key>(Key{}) : std::nullopt;
      auto opened = open_description(rest, psk);
      if (!opened.ok()) {
        if (opened.error().detail == 0) std::abort();
        return 0;
      }
      DescriptionAssembler a;
      for (int i = 0; i < 2; ++i) {
        auto whole = a.add(opened->fragment);
        if (!whole.ok()) {
          if (whole.error().detail == 0) std::abort();
          return 0;
        }
        if (whole->has_value()) parse_and_check((*whole)->bytes);
      }
    }
  }
  return 0;
}
