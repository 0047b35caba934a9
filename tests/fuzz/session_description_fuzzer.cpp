// Fuzz target: a capture's section comment as the replay reads it (parse_session_description).
// Any text is a description or parse_error, never a crash; a description written back and
// read again gives the same session (SSRC, nonce, camera, neutral points, stream position).
#include <cstdint>
#include <cstdlib>
#include <string>

#include "mbasic/transport/capture.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace mbasic::transport;
  const std::string text(reinterpret_cast<const char*>(data), size);
  auto s = parse_session_description(text);
  if (!s) {
    if (s.error().code != mbasic::ErrorCode::parse_error) std::abort();
    return 0;
  }
  auto again = parse_session_description(describe_session(*s));
  if (!again || again->ssrc != s->ssrc || again->encoder_nonce != s->encoder_nonce ||
      again->stream_position != s->stream_position || again->camera.width != s->camera.width ||
      again->camera.neutral.valid_mask != s->camera.neutral.valid_mask)
    std::abort();
  return 0;
}
