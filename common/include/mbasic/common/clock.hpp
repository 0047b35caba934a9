#pragma once
// The daemons' clock: the steady clock in microseconds. The encoder stamps capture and send
// times with it, the decoder arrival and render times: on one machine a harness reads latency
// from their difference.
#include <chrono>
#include <cstdint>

namespace mbasic {

inline std::int64_t steady_now_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace mbasic
