#include "mbasic/transport/capture.hpp"

#include "mbasic/protocol/rtp.hpp"

#include <pcap/pcap.h>

#include <array>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>

namespace mbasic::transport {
namespace {

Error bad(const std::string& what) { return make_error(ErrorCode::malformed_packet, "capture frame: " + what); }

std::uint16_t be16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] << 8 | p[1]); }
std::uint32_t be32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) << 24 | static_cast<std::uint32_t>(p[1]) << 16 |
         static_cast<std::uint32_t>(p[2]) << 8 | p[3];
}

// UDP or TCP inside an IPv4 or IPv6 packet.
Result<std::optional<TransportPacket>> decode_ip(std::span<const std::uint8_t> ip) {
  if (ip.empty()) return bad("empty IP packet");
  const unsigned version = ip[0] >> 4;
  std::uint8_t proto = 0;
  std::span<const std::uint8_t> l4;
  TransportPacket out;
  if (version == 4) {
    if (ip.size() < 20) return bad("IPv4 header truncated");
    const std::size_t ihl = (ip[0] & 0x0f) * 4u;
    const std::size_t total = be16(&ip[2]);
    if (ihl < 20 || total < ihl || total > ip.size()) return bad("IPv4 lengths inconsistent");
    const std::uint16_t frag = be16(&ip[6]);
    if ((frag & 0x1fff) != 0 || (frag & 0x2000) != 0) return std::optional<TransportPacket>{};  // a fragment: skipped
    proto = ip[9];
    boost::asio::ip::address_v4::bytes_type s, d;
    std::memcpy(s.data(), &ip[12], 4);
    std::memcpy(d.data(), &ip[16], 4);
    out.from.address = boost::asio::ip::address_v4(s);
    out.to.address = boost::asio::ip::address_v4(d);
    l4 = ip.subspan(ihl, total - ihl);
  } else if (version == 6) {
    if (ip.size() < 40) return bad("IPv6 header truncated");
    const std::size_t plen = be16(&ip[4]);
    if (40 + plen > ip.size()) return bad("IPv6 payload length past the frame");
    std::uint8_t next = ip[6];
    std::size_t at = 40;
    // Extension headers: hop-by-hop, routing, destination options; a fragment is skipped.
    while (next == 0 || next == 43 || next == 60 || next == 44) {
      if (next == 44) return std::optional<TransportPacket>{};
      if (at + 8 > 40 + plen) return bad("IPv6 extension header truncated");
      const std::size_t len = (ip[at + 1] + 1u) * 8u;
      next = ip[at];
      at += len;
      if (at > 40 + plen) return bad("IPv6 extension header past the payload");
    }
    proto = next;
    boost::asio::ip::address_v6::bytes_type s, d;
    std::memcpy(s.data(), &ip[8], 16);
    std::memcpy(d.data(), &ip[24], 16);
    out.from.address = boost::asio::ip::address_v6(s);
    out.to.address = boost::asio::ip::address_v6(d);
    l4 = ip.subspan(at, 40 + plen - at);
  } else {
    return bad("IP version " + std::to_string(version));
  }
  if (proto == 17) {
    if (l4.size() < 8) return bad("UDP header truncated");
    const std::size_t len = be16(&l4[4]);
    if (len < 8 || len > l4.size()) return bad("UDP length inconsistent");
    out.protocol = TransportPacket::Protocol::udp;
    out.from.port = be16(&l4[0]);
    out.to.port = be16(&l4[2]);
    out.payload.assign(l4.begin() + 8, l4.begin() + static_cast<std::ptrdiff_t>(len));
    return std::optional<TransportPacket>(std::move(out));
  }
  if (proto == 6) {
    if (l4.size() < 20) return bad("TCP header truncated");
    const std::size_t off = (l4[12] >> 4) * 4u;
    if (off < 20 || off > l4.size()) return bad("TCP data offset inconsistent");
    out.protocol = TransportPacket::Protocol::tcp;
    out.from.port = be16(&l4[0]);
    out.to.port = be16(&l4[2]);
    out.tcp_sequence = be32(&l4[4]);
    out.tcp_syn = (l4[13] & 0x02) != 0;
    out.payload.assign(l4.begin() + static_cast<std::ptrdiff_t>(off), l4.end());
    return std::optional<TransportPacket>(std::move(out));
  }
  return std::optional<TransportPacket>{};
}

// The IP packet after a link header whose protocol field is an EtherType.
Result<std::optional<TransportPacket>> by_ethertype(std::uint16_t type, std::span<const std::uint8_t> rest) {
  if (type == 0x0800 || type == 0x86dd) return decode_ip(rest);
  return std::optional<TransportPacket>{};
}

}  // namespace

Result<std::optional<TransportPacket>> decode_captured_frame(int link_type, std::span<const std::uint8_t> f) {
  // libpcap reports LINKTYPE_RAW (101) as its DLT_RAW, 12 on Linux (14 on some BSDs).
  if (link_type == 12 || link_type == 14) link_type = static_cast<int>(LinkType::raw);
  switch (static_cast<LinkType>(link_type)) {
    case LinkType::null:
    case LinkType::loop:
      if (f.size() < 4) return bad("loopback header truncated");
      return decode_ip(f.subspan(4));
    case LinkType::ethernet: {
      if (f.size() < 14) return bad("Ethernet header truncated");
      std::size_t at = 12;
      std::uint16_t type = be16(&f[at]);
      for (int tags = 0; (type == 0x8100 || type == 0x88a8) && tags < 2; ++tags) {
        at += 4;
        if (f.size() < at + 2) return bad("VLAN tag truncated");
        type = be16(&f[at]);
      }
      return by_ethertype(type, f.subspan(at + 2));
    }
    case LinkType::raw:
    case LinkType::ipv4:
    case LinkType::ipv6:
      return decode_ip(f);
    case LinkType::linux_sll:
      if (f.size() < 16) return bad("Linux cooked header truncated");
      return by_ethertype(be16(&f[14]), f.subspan(16));
    case LinkType::linux_sll2:
      if (f.size() < 20) return bad("Linux cooked v2 header truncated");
      return by_ethertype(be16(&f[0]), f.subspan(20));
  }
  return make_error(ErrorCode::unsupported, "capture: link type " + std::to_string(link_type) + " is not supported");
}

// --- Reading ---

struct CaptureReader::Handle {
  pcap_t* pcap = nullptr;
  ~Handle() {
    if (pcap) pcap_close(pcap);
  }
};

namespace {

// The comment of a pcapng file's first section header block, read directly (libpcap does
// not expose it).
std::string section_comment(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::array<std::uint8_t, 28> head{};
  if (!in.read(reinterpret_cast<char*>(head.data()), head.size())) return {};
  auto u32 = [&](const std::uint8_t* p, bool little) {
    return little ? (static_cast<std::uint32_t>(p[3]) << 24 | static_cast<std::uint32_t>(p[2]) << 16 | p[1] << 8 | p[0])
                  : be32(p);
  };
  if (!(head[0] == 0x0a && head[1] == 0x0d && head[2] == 0x0d && head[3] == 0x0a)) return {};
  const bool little = head[8] == 0x4d;  // byte-order magic 0x1A2B3C4D
  const std::uint32_t total = u32(&head[4], little);
  if (total < 28 || total > 1 << 20) return {};
  std::vector<std::uint8_t> block(total);
  in.seekg(0);
  if (!in.read(reinterpret_cast<char*>(block.data()), total)) return {};
  std::size_t at = 24;
  while (at + 4 <= total - 4) {
    const std::uint16_t code = little ? static_cast<std::uint16_t>(block[at] | block[at + 1] << 8) : be16(&block[at]);
    const std::uint16_t len =
        little ? static_cast<std::uint16_t>(block[at + 2] | block[at + 3] << 8) : be16(&block[at + 2]);
    if (code == 0 || at + 4 + len > total - 4) break;
    if (code == 1)
      return std::string(block.begin() + static_cast<std::ptrdiff_t>(at + 4),
                         block.begin() + static_cast<std::ptrdiff_t>(at + 4 + len));
    at += 4 + ((len + 3u) & ~3u);
  }
  return {};
}

}  // namespace

CaptureReader::~CaptureReader() = default;

Result<std::unique_ptr<CaptureReader>> CaptureReader::open(const std::string& path) {
  std::ifstream probe(path, std::ios::binary);
  if (!probe) return make_error(ErrorCode::not_found, "capture " + path + ": cannot be opened");
  char err[PCAP_ERRBUF_SIZE] = {};
  pcap_t* p = pcap_open_offline_with_tstamp_precision(path.c_str(), PCAP_TSTAMP_PRECISION_MICRO, err);
  if (!p) return make_error(ErrorCode::io_error, "capture " + path + ": " + err);
  auto r = std::unique_ptr<CaptureReader>(new CaptureReader());
  r->handle_ = std::make_unique<Handle>();
  r->handle_->pcap = p;
  r->link_type_ = pcap_datalink(p);
  switch (r->link_type_) {
    case 0:
    case 1:
    case 12:
    case 14:
    case 101:
    case 108:
    case 113:
    case 228:
    case 229:
    case 276:
      break;
    default:
      return make_error(
          ErrorCode::unsupported,
          "capture " + path + ": link type " + std::to_string(r->link_type_) + " (" +
              (pcap_datalink_val_to_name(r->link_type_) ? pcap_datalink_val_to_name(r->link_type_) : "?") +
              ") is not supported");
  }
  r->comment_ = section_comment(path);
  return r;
}

Result<std::optional<CapturedFrame>> CaptureReader::next() {
  pcap_pkthdr* h = nullptr;
  const std::uint8_t* data = nullptr;
  const int rc = pcap_next_ex(handle_->pcap, &h, &data);
  if (rc == PCAP_ERROR_BREAK) return std::optional<CapturedFrame>{};
  if (rc != 1)
    return make_error(ErrorCode::io_error,
                      "capture damaged after " + std::to_string(frames_) + " frames: " + pcap_geterr(handle_->pcap));
  ++frames_;
  CapturedFrame f;
  f.time_us = static_cast<std::int64_t>(h->ts.tv_sec) * 1000000 + h->ts.tv_usec;
  f.bytes.assign(data, data + h->caplen);
  f.truncated = h->caplen < h->len;
  return std::optional<CapturedFrame>(std::move(f));
}

// --- Writing ---

struct PcapngWriter::File {
  std::ofstream out;
};

namespace {

void put16(std::vector<std::uint8_t>& b, std::uint16_t v) {  // little-endian blocks
  b.push_back(static_cast<std::uint8_t>(v));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  put16(b, static_cast<std::uint16_t>(v));
  put16(b, static_cast<std::uint16_t>(v >> 16));
}
void pad4(std::vector<std::uint8_t>& b) {
  while (b.size() % 4) b.push_back(0);
}
// A block: type, total length, body, total length.
std::vector<std::uint8_t> block(std::uint32_t type, const std::vector<std::uint8_t>& body) {
  std::vector<std::uint8_t> b;
  const auto total = static_cast<std::uint32_t>(12 + body.size());
  put32(b, type);
  put32(b, total);
  b.insert(b.end(), body.begin(), body.end());
  put32(b, total);
  return b;
}

std::uint16_t ones_complement(std::uint32_t sum) {
  while (sum >> 16) sum = (sum & 0xffff) + (sum >> 16);
  return static_cast<std::uint16_t>(~sum);
}
void add_words(std::uint32_t& sum, const std::uint8_t* p, std::size_t n) {
  for (std::size_t i = 0; i + 1 < n; i += 2) sum += be16(p + i);
  if (n % 2) sum += static_cast<std::uint32_t>(p[n - 1]) << 8;
}
void push_be16(std::vector<std::uint8_t>& b, std::uint16_t v) {
  b.push_back(static_cast<std::uint8_t>(v >> 8));
  b.push_back(static_cast<std::uint8_t>(v));
}

// An IP + UDP packet around the payload, with correct checksums.
std::vector<std::uint8_t> ip_udp(const Endpoint& from, const Endpoint& to, std::span<const std::uint8_t> payload) {
  std::vector<std::uint8_t> udp;
  const auto ulen = static_cast<std::uint16_t>(8 + payload.size());
  push_be16(udp, from.port);
  push_be16(udp, to.port);
  push_be16(udp, ulen);
  push_be16(udp, 0);
  udp.insert(udp.end(), payload.begin(), payload.end());
  std::vector<std::uint8_t> ip;
  std::uint32_t sum = 0;
  if (from.address.is_v4() && to.address.is_v4()) {
    const auto s = from.address.to_v4().to_bytes(), d = to.address.to_v4().to_bytes();
    ip = {0x45, 0, 0, 0, 0, 0, 0x40, 0, 64, 17, 0, 0};
    const auto total = static_cast<std::uint16_t>(20 + udp.size());
    ip[2] = static_cast<std::uint8_t>(total >> 8);
    ip[3] = static_cast<std::uint8_t>(total);
    ip.insert(ip.end(), s.begin(), s.end());
    ip.insert(ip.end(), d.begin(), d.end());
    std::uint32_t hsum = 0;
    add_words(hsum, ip.data(), ip.size());
    const std::uint16_t hc = ones_complement(hsum);
    ip[10] = static_cast<std::uint8_t>(hc >> 8);
    ip[11] = static_cast<std::uint8_t>(hc);
    add_words(sum, s.data(), 4);
    add_words(sum, d.data(), 4);
  } else {
    const auto s = from.address.is_v6()
                       ? from.address.to_v6().to_bytes()
                       : boost::asio::ip::make_address_v6(boost::asio::ip::v4_mapped, from.address.to_v4()).to_bytes();
    const auto d = to.address.is_v6()
                       ? to.address.to_v6().to_bytes()
                       : boost::asio::ip::make_address_v6(boost::asio::ip::v4_mapped, to.address.to_v4()).to_bytes();
    ip = {0x60, 0, 0, 0};
    push_be16(ip, static_cast<std::uint16_t>(udp.size()));
    ip.push_back(17);
    ip.push_back(64);
    ip.insert(ip.end(), s.begin(), s.end());
    ip.insert(ip.end(), d.begin(), d.end());
    add_words(sum, s.data(), 16);
    add_words(sum, d.data(), 16);
  }
  sum += 17 + static_cast<std::uint32_t>(udp.size());
  add_words(sum, udp.data(), udp.size());
  std::uint16_t c = ones_complement(sum);
  if (c == 0) c = 0xffff;
  udp[6] = static_cast<std::uint8_t>(c >> 8);
  udp[7] = static_cast<std::uint8_t>(c);
  ip.insert(ip.end(), udp.begin(), udp.end());
  return ip;
}

}  // namespace

PcapngWriter::~PcapngWriter() = default;

Result<std::unique_ptr<PcapngWriter>> PcapngWriter::create(const std::string& path, const std::string& comment) {
  auto w = std::unique_ptr<PcapngWriter>(new PcapngWriter());
  w->file_ = std::make_unique<File>();
  w->file_->out.open(path, std::ios::binary | std::ios::trunc);
  if (!w->file_->out) return make_error(ErrorCode::io_error, "cannot write the capture " + path);
  std::vector<std::uint8_t> shb;
  put32(shb, 0x1a2b3c4d);
  put16(shb, 1);
  put16(shb, 0);
  put32(shb, 0xffffffff);  // section length unknown
  put32(shb, 0xffffffff);
  auto option = [](std::vector<std::uint8_t>& b, std::uint16_t code, const std::string& v) {
    put16(b, code);
    put16(b, static_cast<std::uint16_t>(v.size()));
    b.insert(b.end(), v.begin(), v.end());
    pad4(b);
  };
  if (!comment.empty()) option(shb, 1, comment.substr(0, 60000));
  option(shb, 4, "mbasic");  // shb_userappl
  put32(shb, 0);             // opt_endofopt
  std::vector<std::uint8_t> idb;
  put16(idb, 101);  // LINKTYPE_RAW
  put16(idb, 0);
  put32(idb, 0);  // snaplen: no limit
  const auto a = block(0x0a0d0d0a, shb), b = block(1, idb);
  w->file_->out.write(reinterpret_cast<const char*>(a.data()), static_cast<std::streamsize>(a.size()));
  w->file_->out.write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
  if (!w->file_->out) return make_error(ErrorCode::io_error, "cannot write the capture " + path);
  return w;
}

Result<void> PcapngWriter::write_udp(std::int64_t time_us, const Endpoint& from, const Endpoint& to,
                                     std::span<const std::uint8_t> payload) {
  const auto pkt = ip_udp(from, to, payload);
  std::vector<std::uint8_t> epb;
  put32(epb, 0);  // interface 0
  const auto t = static_cast<std::uint64_t>(time_us);
  put32(epb, static_cast<std::uint32_t>(t >> 32));
  put32(epb, static_cast<std::uint32_t>(t));
  put32(epb, static_cast<std::uint32_t>(pkt.size()));
  put32(epb, static_cast<std::uint32_t>(pkt.size()));
  epb.insert(epb.end(), pkt.begin(), pkt.end());
  pad4(epb);
  const auto blk = block(6, epb);
  file_->out.write(reinterpret_cast<const char*>(blk.data()), static_cast<std::streamsize>(blk.size()));
  file_->out.flush();
  if (!file_->out) return make_error(ErrorCode::io_error, "cannot write to the capture");
  return {};
}

std::string describe_session(const SessionDescription& s) {
  std::string nonce;
  char hex[3];
  for (auto b : s.encoder_nonce) std::snprintf(hex, sizeof hex, "%02x", b), nonce += hex;
  char buf[320];
  // The intrinsics with 17 significant digits: they read back exactly, and any double fits.
  std::snprintf(buf, sizeof buf,
                "mbasic-session v1 ssrc=%08x pt=%u secure=%d nonce=%s camera=%.17g,%.17g,%.17g,%.17g,%u,%u", s.ssrc,
                s.payload_type, s.secure ? 1 : 0, nonce.c_str(), s.camera.fx, s.camera.fy, s.camera.cx, s.camera.cy,
                s.camera.width, s.camera.height);
  std::string out = buf;
  if (s.stream_position) out += " position=" + std::to_string(*s.stream_position);
  if (s.profile != PointProfile::paper) out += " profile=" + std::to_string(static_cast<unsigned>(s.profile));
  if (s.tag_bytes != protocol::kTagBytes) out += " tag=" + std::to_string(s.tag_bytes);
  // The speaker's neutral points as they crossed the wire (float32; 9 digits give them back
  // exactly), so a replay calibrates as the live decoder did.
  const FeaturePointSet& n = s.camera.neutral;
  if (n.valid_mask) {
    std::snprintf(buf, sizeof buf, " neutral=%06llx", static_cast<unsigned long long>(n.valid_mask));
    out += buf;
    for (std::size_t k = 0; k < kMaxPointCount; ++k) {
      if (!((n.valid_mask >> k) & 1u)) continue;
      std::snprintf(buf, sizeof buf, ":%.9g,%.9g", static_cast<double>(static_cast<float>(n.position[k].x)),
                    static_cast<double>(static_cast<float>(n.position[k].y)));
      out += buf;
    }
  }
  return out;
}

Result<SessionDescription> parse_session_description(const std::string& text) {
  SessionDescription s;
  char nonce[2 * protocol::kSessionNonceBytes + 1] = {};
  unsigned ssrc = 0, pt = 0, secure = 0, w = 0, h = 0;
  const int n = std::sscanf(text.c_str(),
                            "mbasic-session v1 ssrc=%8x pt=%u secure=%u nonce=%32[0-9a-f] camera=%lf,%lf,%lf,%lf,%u,%u",
                            &ssrc, &pt, &secure, nonce, &s.camera.fx, &s.camera.fy, &s.camera.cx, &s.camera.cy, &w, &h);
  if (n != 10 || std::strlen(nonce) != 2 * protocol::kSessionNonceBytes || pt < 96 || pt > 127 || w == 0 || h == 0 ||
      w > 65535 || h > 65535)
    return make_error(ErrorCode::parse_error, "capture comment: not an mbasic session description");
  s.ssrc = ssrc;
  s.payload_type = static_cast<std::uint8_t>(pt);
  s.secure = secure != 0;
  for (std::size_t i = 0; i < protocol::kSessionNonceBytes; ++i) {
    unsigned v = 0;
    std::sscanf(nonce + 2 * i, "%2x", &v);
    s.encoder_nonce[i] = static_cast<std::uint8_t>(v);
  }
  s.camera.width = static_cast<std::uint16_t>(w);
  s.camera.height = static_cast<std::uint16_t>(h);
  // The same checks as a Calibration from the control channel ([R33]).
  if (auto cam = PinholeCamera::create(s.camera.fx, s.camera.fy, s.camera.cx, s.camera.cy, w, h); !cam)
    return make_error(ErrorCode::parse_error, "capture comment: " + cam.error().message);
  // Optional: " position=N" (decimal, below 2^48).
  if (const auto at = text.find(" position="); at != std::string::npos) {
    const char* c = text.c_str() + at + 10;
    char* end = nullptr;
    errno = 0;
    const unsigned long long v = std::isdigit(static_cast<unsigned char>(*c)) ? std::strtoull(c, &end, 10) : 0;
    if (end == nullptr || end == c || errno == ERANGE || v > protocol::kMaxExtendedSequence ||
        (*end != '\0' && *end != ' '))
      return make_error(ErrorCode::parse_error, "capture comment: the stream position is not a number below 2^48");
    s.stream_position = v;
  }
  // Optional: " profile=N" (a point profile this build decodes).
  if (const auto at = text.find(" profile="); at != std::string::npos) {
    const char* c = text.c_str() + at + 9;
    if (*c < '0' || *c > static_cast<char>('0' + kMaxPointProfile) || (c[1] != '\0' && c[1] != ' '))
      return make_error(ErrorCode::parse_error, "capture comment: the point profile is not 0 to 3");
    s.profile = static_cast<PointProfile>(*c - '0');
  }
  // Optional: " tag=10" (the datagrams' tag length; 16 when absent).
  if (const auto at = text.find(" tag="); at != std::string::npos) {
    const std::string_view v(text.c_str() + at + 5);
    if (v.substr(0, 2) != "10" || (v.size() > 2 && v[2] != ' '))
      return make_error(ErrorCode::parse_error,
                        "capture comment: the tag length is not 10 (16 is the default, not written)");
    s.tag_bytes = protocol::kShortTagBytes;
  }
  // Optional: " neutral=MASK:x,y:x,y..." (one pair per set bit of the 41-bit mask).
  if (const auto at = text.find(" neutral="); at != std::string::npos) {
    const char* c = text.c_str() + at + 9;
    char* end = nullptr;
    errno = 0;
    const unsigned long long mask = std::isxdigit(static_cast<unsigned char>(*c)) ? std::strtoull(c, &end, 16) : 0;
    if (end == nullptr || end == c || errno == ERANGE || mask >= (1ull << kMaxPointCount))
      return make_error(ErrorCode::parse_error, "capture comment: the neutral points' mask is not a 41-bit hex number");
    c = end;
    for (std::size_t k = 0; k < kMaxPointCount; ++k) {
      if (!((mask >> k) & 1u)) continue;
      float x = 0, y = 0;
      int used = 0;
      if (std::sscanf(c, ":%g,%g%n", &x, &y, &used) != 2 || !std::isfinite(x) || !std::isfinite(y) ||
          std::abs(x) > 1e5f || std::abs(y) > 1e5f)
        return make_error(ErrorCode::parse_error, "capture comment: a neutral point is not two finite numbers");
      s.camera.neutral.set(static_cast<FeaturePointId>(k), Vec2(x, y), 1.0f);
      c += used;
    }
    if (*c != '\0' && *c != ' ')
      return make_error(ErrorCode::parse_error, "capture comment: more neutral points than the mask says");
  }
  return s;
}

}  // namespace mbasic::transport
