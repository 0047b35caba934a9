#pragma once
// Log lines on stderr with levels: "program: [level] message". A Logger is a value each
// daemon makes from its --log-level; nothing global.
#include <cstdarg>
#include <cstdio>
#include <string>
#include <string_view>

#include "mbasic/common/result.hpp"

namespace mbasic {

enum class LogLevel { trace = 0, debug, info, warn, error };

// A program's failure, before or instead of its logger: "PROGRAM: MESSAGE" on stderr; returns
// code, the exit code.
inline int report_failure(std::string_view program, const Error& e, int code) {
  std::fprintf(stderr, "%.*s: %s\n", static_cast<int>(program.size()), program.data(), e.message.c_str());
  return code;
}

inline Result<LogLevel> parse_log_level(std::string_view s) {
  if (s == "trace") return LogLevel::trace;
  if (s == "debug") return LogLevel::debug;
  if (s == "info") return LogLevel::info;
  if (s == "warn") return LogLevel::warn;
  if (s == "error") return LogLevel::error;
  return make_error(ErrorCode::parse_error, "log level \"" + std::string(s) + "\": trace, debug, info, warn or error");
}

class Logger {
 public:
  Logger(std::string program, LogLevel min) : program_(std::move(program)), min_(min) {}
  bool enabled(LogLevel l) const noexcept { return l >= min_; }
  void log(LogLevel l, const char* format, ...) const __attribute__((format(printf, 3, 4))) {
    if (!enabled(l)) return;
    static constexpr const char* kNames[] = {"trace", "debug", "info", "warn", "error"};
    char buf[2048];
    va_list ap;
    va_start(ap, format);
    std::vsnprintf(buf, sizeof buf, format, ap);
    va_end(ap);
    std::fprintf(stderr, "%s: [%s] %s\n", program_.c_str(), kNames[static_cast<int>(l)], buf);
  }

 private:
  std::string program_;
  LogLevel min_;
};

}  // namespace mbasic
