#pragma once
// The capture pipeline of mbasic-encoder (daemon.cpp). Exit codes: 0 the source ended, the
// frame limit was reached or a signal came; 2 bad flag value; 6 an output file; 7 the source
// does not exist; 8 the source cannot be had; 9 network (address, port in use); 10 key
// (missing, unreadable, or no key for a non-loopback address).
#include "mbasic/common/log.hpp"
#include "mbasic/encoder/command_line.hpp"

namespace mbasic::encoder {
int run_capture_pipeline(const EncoderOptions& options);
// "mbasic-encoder: MESSAGE" on stderr; returns code (the exit code).
inline int fail(const Error& e, int code) { return report_failure("mbasic-encoder", e, code); }
}  // namespace mbasic::encoder
