// Fuzz target: the frame payload decoder of each profile (the lip contour and the eyes apart and together), on a fresh decoder and on one that
// holds a frame of the payload's own version (so predicted-frame paths of both versions are
// reached). Every rejected payload must leave the state as it
// was; every accepted frame must be valid points inside the limits.
#include <cstdint>
#include <cstdlib>
#include <span>

#include "fuzz_support.hpp"
#include "mbasic/protocol/frame_codec.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace mbasic::protocol;
  const std::span<const std::uint8_t> input(data, size);
  for (const Profile profile : {Profile::paper, Profile::lip_contour, Profile::eyes, Profile::lip_contour_eyes}) {
    FrameDecoder fresh(mbasic::fuzz::limits(), profile);
    mbasic::fuzz::check_decode(fresh, input);
    const unsigned version = size ? data[0] >> 6 : kCodecVersion;
    FrameDecoder synced = mbasic::fuzz::synced_decoder(profile, version == 1 ? 1u : kCodecVersion);
    mbasic::fuzz::check_decode(synced, input);
  }
  return 0;
}
