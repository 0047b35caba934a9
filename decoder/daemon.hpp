#pragma once
// The display pipeline of mbasic-decoder (daemon.cpp). Exit codes: 0 the session ended
// normally or by a signal, 2 bad flag value, 4 head model, 5 OpenGL, 6 an output file,
// 9 network (address, port in use, connection lost), 10 key (missing, wrong, policy),
// 11 the encoder speaks another protocol version or sends an unusable calibration,
// 12 a capture that cannot be read, is damaged, or holds no mbasic session (--replay).
#include "mbasic/common/log.hpp"
#include "mbasic/decoder/command_line.hpp"

namespace mbasic::decoder {
int run_display_pipeline(const DecoderOptions& options);
int run_replay(const DecoderOptions& options);
// "mbasic-decoder: MESSAGE" on stderr; returns code (the exit code).
inline int fail(const Error& e, int code) { return report_failure("mbasic-decoder", e, code); }
}  // namespace mbasic::decoder
