#pragma once
// protocol/: the parameter protocol as a pure codec (bytes in, structs out; no sockets, no
// clock). docs/protocol.md is its specification. The Asio glue is protocol/transport/.
#include "mbasic/protocol/arithmetic_coder.hpp"  // ArithmeticEncoder/Decoder, SymbolContext, BitContext
#include "mbasic/protocol/bit_io.hpp"            // BitWriter / BitReader with a sticky error
#include "mbasic/protocol/control.hpp"           // control messages and their framer
#include "mbasic/protocol/control_session.hpp"   // ControlSession: the control channel's state machine
#include "mbasic/protocol/description.hpp"       // the stream's description of itself: fragments, assembler
#include "mbasic/protocol/frame_codec.hpp"       // FrameEncoder / FrameDecoder: key and predicted frames
#include "mbasic/protocol/rate_control.hpp"      // RateController: a target rate held by the quantization step
#include "mbasic/protocol/reorder_buffer.hpp"    // ReorderBuffer: datagrams back in sequence order
#include "mbasic/protocol/rtp.hpp"               // RtpHeader, SequenceTracker (RFC 3550 A.1)
#include "mbasic/protocol/secure.hpp"            // PacketSealer / PacketOpener (ChaCha20-Poly1305), keys
