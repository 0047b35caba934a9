// Fuzz target: the control channel's framer and message parser, fed in uneven chunks (the
// first byte of the input picks the chunk size), then every message through a session of
// each role (the decoder's also told to report at once after each, as when it is ready).
#include <cstdint>
#include <cstdlib>
#include <span>

#include "mbasic/protocol/control.hpp"
#include "mbasic/protocol/control_session.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace mbasic::protocol;
  if (size == 0) return 0;
  const std::size_t chunk = 1 + data[0] % 64;
  ControlFramer framer({4096});
  Key key{};
  auto session = ControlSession::decoder(key, SessionNonce{}, SessionClock::time_point{});
  auto encoder =
      ControlSession::encoder(key, SessionNonce{}, SessionParams{}, Calibration{}, SessionClock::time_point{});
  for (std::size_t pos = 1; pos < size; pos += chunk) {
    framer.feed(std::span(data + pos, std::min(chunk, size - pos)));
    for (;;) {
      auto r = framer.next();
      if (!r.ok()) {
        if (r.error().detail == 0) std::abort();
        return 0;  // poisoned: a real connection closes here
      }
      if (!r->has_value()) break;
      // A parsed message must serialize back to a frame that parses again.
      const auto bytes = serialize(**r);
      if (!parse_control_message(bytes, {4096}).ok()) std::abort();
      (void)session.on_message(**r, SessionClock::time_point{});
      session.send_report_now(SessionClock::time_point{});
      (void)encoder.on_message(**r, SessionClock::time_point{});
      (void)session.take_outgoing();
      (void)encoder.take_outgoing();
    }
  }
  return 0;
}
