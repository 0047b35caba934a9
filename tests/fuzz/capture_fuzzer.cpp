// Fuzz target: one captured frame to its UDP or TCP packet, under every link type the reader
// knows (the first input byte picks it). A frame is a packet, nothing, or an error, never a
// read past its end; a packet's payload lies inside the frame.
#include <array>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "mbasic/transport/capture.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static constexpr std::array<int, 10> kLinkTypes = {0, 1, 12, 101, 108, 113, 228, 229, 276, 999};
  const int link = kLinkTypes[data[0] % kLinkTypes.size()];
  const std::span<const std::uint8_t> frame(data + 1, size - 1);
  auto r = mbasic::transport::decode_captured_frame(link, frame);
  if (r && *r && (*r)->payload.size() > frame.size()) std::abort();
  return 0;
}
