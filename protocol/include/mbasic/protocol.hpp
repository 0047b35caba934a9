#pragma once
// protocol/: the parameter codec, a pure library (bytes in, structs out; no sockets).
// Specified in docs/protocol.md.
#include "mbasic/protocol/bit_io.hpp"  // BitWriter / BitReader with a sticky error
