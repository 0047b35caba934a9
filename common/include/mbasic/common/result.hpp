#pragma once
// Result<T>: a value or an Error, for failures that come from data (files, packets, frames,
// flags). Programmer errors are assertions instead; see docs/conventions.md.

#include <cassert>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <variant>

namespace mbasic {

// One error type for the whole project: a code a caller can switch on, and a message a
// person can read. Modules add their own codes to this list rather than new error types.
enum class ErrorCode {
  invalid_argument,   // a value outside its documented range (NaN, zero focal length, ...)
  parse_error,        // malformed text (JSON, TOML, command line)
  io_error,           // a file or device could not be read or written
  not_found,          // a named thing (point, muscle, expression, file) does not exist
  degenerate,         // geometry with no unique answer (collinear, coincident, behind camera)
  malformed_packet,   // bytes that break a rule of docs/protocol.md
  unsupported,        // a version, profile or format this build does not speak
  auth_failed,        // a tag, key or challenge did not verify
  no_face,            // the analyzer found no face in the frame
  unavailable,        // a resource (GL context, camera, port) cannot be had
  missing_reference,  // a predicted frame whose reference this decoder does not hold
  replayed,           // a packet seen before (replay window)
  end_of_stream,      // a finite source (file, image list, capture) has no more frames
};

const char* to_string(ErrorCode code) noexcept;

struct Error {
  ErrorCode code;
  std::string message;
  // A module's finer code where it has one: for protocol/ the number n of the rule [Rn] of
  // docs/protocol.md that the input broke; 0 when none.
  int detail = 0;
};

template <typename T>
class [[nodiscard]] Result {
 public:
  Result(T value) : state_(std::move(value)) {}      // NOLINT: implicit on purpose
  Result(Error error) : state_(std::move(error)) {}  // NOLINT: implicit on purpose

  bool ok() const noexcept { return state_.index() == 0; }
  explicit operator bool() const noexcept { return ok(); }

  // Taking the value of an error is a programmer error: it aborts with the error's message,
  // in release builds too.
  const T& value() const& {
    check();
    return std::get<0>(state_);
  }
  T& value() & {
    check();
    return std::get<0>(state_);
  }
  T&& value() && {
    check();
    return std::get<0>(std::move(state_));
  }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

  const Error& error() const {
    assert(!ok() && "Result::error(): called on a value");
    return std::get<1>(state_);
  }

 private:
  void check() const {
    if (!ok()) [[unlikely]] {
      std::fprintf(stderr, "Result::value(): called on an error: %s\n", std::get<1>(state_).message.c_str());
      std::abort();
    }
  }
  std::variant<T, Error> state_;
};

// Result<void>: success or an Error.
template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Error error) : error_(std::move(error)), ok_(false) {}  // NOLINT: implicit on purpose

  bool ok() const noexcept { return ok_; }
  explicit operator bool() const noexcept { return ok_; }
  const Error& error() const {
    assert(!ok_ && "Result<void>::error(): called on success");
    return error_;
  }

 private:
  Error error_{ErrorCode::invalid_argument, {}};
  bool ok_ = true;
};

inline Error make_error(ErrorCode code, std::string message, int detail = 0) {
  return Error{code, std::move(message), detail};
}

}  // namespace mbasic
