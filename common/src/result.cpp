#include "mbasic/common/result.hpp"

namespace mbasic {

const char* to_string(ErrorCode code) noexcept {
  switch (code) {
    case ErrorCode::invalid_argument:
      return "invalid_argument";
    case ErrorCode::parse_error:
      return "parse_error";
    case ErrorCode::io_error:
      return "io_error";
    case ErrorCode::not_found:
      return "not_found";
    case ErrorCode::degenerate:
      return "degenerate";
    case ErrorCode::malformed_packet:
      return "malformed_packet";
    case ErrorCode::unsupported:
      return "unsupported";
    case ErrorCode::auth_failed:
      return "auth_failed";
    case ErrorCode::no_face:
      return "no_face";
    case ErrorCode::unavailable:
      return "unavailable";
    case ErrorCode::missing_reference:
      return "missing_reference";
    case ErrorCode::replayed:
      return "replayed";
    case ErrorCode::end_of_stream:
      return "end_of_stream";
  }
  return "unknown";
}

}  // namespace mbasic
