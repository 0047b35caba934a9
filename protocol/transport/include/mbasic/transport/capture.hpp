#pragma once
// Packet captures: reading pcap and pcapng files (libpcap) down to UDP datagrams and TCP
// segments, and writing pcapng files of a session's datagrams (by hand: libpcap 1.10 writes
// only classic pcap). The frame decoding is a pure function, fuzzed with the other parsers.

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "mbasic/common/result.hpp"
#include "mbasic/protocol/control.hpp"
#include "mbasic/protocol/secure.hpp"
#include "mbasic/transport/address.hpp"

namespace mbasic::transport {

// Link-layer types (the LINKTYPE_ values of pcap files) this reader understands.
enum class LinkType : int {
  null = 0,         // BSD loopback: 4-byte address family, host byte order
  ethernet = 1,     // with 802.1Q VLAN tags
  raw = 101,        // raw IPv4 or IPv6
  linux_sll = 113,  // Linux cooked v1 (tcpdump -i any)
  loop = 108,       // OpenBSD loopback: 4-byte address family, network byte order
  ipv4 = 228,
  ipv6 = 229,
  linux_sll2 = 276,  // Linux cooked v2 (tshark -i any)
};

struct TransportPacket {
  enum class Protocol { udp, tcp } protocol = Protocol::udp;
  Endpoint from, to;
  std::uint32_t tcp_sequence = 0;
  bool tcp_syn = false;
  std::vector<std::uint8_t> payload;
};

// One captured frame to its UDP or TCP packet. nullopt: something else (ARP, ICMP, an IP
// fragment after the first, another link type's control frames). Errors: malformed_packet
// for a truncated or inconsistent header; unsupported for an unknown link type.
Result<std::optional<TransportPacket>> decode_captured_frame(int link_type, std::span<const std::uint8_t> frame);

struct CapturedFrame {
  std::int64_t time_us = 0;
  std::vector<std::uint8_t> bytes;
  bool truncated = false;  // the capture kept fewer bytes than were on the wire
};

class CaptureReader {
 public:
  // pcap or pcapng. not_found / io_error / unsupported (a link type this reader lacks).
  static Result<std::unique_ptr<CaptureReader>> open(const std::string& path);
  ~CaptureReader();
  CaptureReader(const CaptureReader&) = delete;
  CaptureReader& operator=(const CaptureReader&) = delete;
  // The next frame; nullopt at the end; io_error when the file is damaged from here on.
  Result<std::optional<CapturedFrame>> next();
  int link_type() const noexcept { return link_type_; }
  // The pcapng section header's comment (mbasic --record puts the session description
  // there); empty for pcap files or when there is none.
  const std::string& comment() const noexcept { return comment_; }
  std::uint64_t frames_read() const noexcept { return frames_; }

 private:
  CaptureReader() = default;
  struct Handle;
  std::unique_ptr<Handle> handle_;
  int link_type_ = 0;
  std::string comment_;
  std::uint64_t frames_ = 0;
};

// pcapng with one raw-IP interface; each datagram gets made-up IPv4/IPv6 and UDP headers
// with the real addresses and ports, so Wireshark and tshark read the file as they would a
// capture.
class PcapngWriter {
 public:
  static Result<std::unique_ptr<PcapngWriter>> create(const std::string& path, const std::string& comment);
  ~PcapngWriter();
  PcapngWriter(const PcapngWriter&) = delete;
  PcapngWriter& operator=(const PcapngWriter&) = delete;
  Result<void> write_udp(std::int64_t time_us, const Endpoint& from, const Endpoint& to,
                         std::span<const std::uint8_t> payload);

 private:
  PcapngWriter() = default;
  struct File;
  std::unique_ptr<File> file_;
};

// What a replay needs to know of a recorded session, kept in the pcapng section comment by
// --record: the SSRC, the payload type, the encoder's nonce (public: it crossed the wire in
// Hello; the media key also needs the pre-shared key), the camera, and where the stream was
// when the recording began (the extended sequence number of its next datagram: a capture of
// a stream past its first 65,536 datagrams cannot be opened from the 16-bit numbers alone).
struct SessionDescription {
  std::uint32_t ssrc = 0;
  std::uint8_t payload_type = protocol::kDefaultPayloadType;
  bool secure = false;
  protocol::SessionNonce encoder_nonce{};
  protocol::Calibration camera;                  // intrinsics and size only
  std::optional<std::uint64_t> stream_position;  // < 2^48; absent in older captures
  PointProfile profile = PointProfile::paper;    // " profile=N" (absent: 0)
  std::size_t tag_bytes = protocol::kTagBytes;   // " tag=10" (absent: 16)
};
std::string describe_session(const SessionDescription& s);
// parse_error when the text is not a description (for example another tool's comment).
Result<SessionDescription> parse_session_description(const std::string& text);

}  // namespace mbasic::transport
