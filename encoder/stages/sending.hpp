#pragma once
// The capture pipeline's coding and sending: the codec (its rate control), the seal, UDP to
// every destination, the stream's description in band and the neutral frame's carousel, the
// recording; the stream position told over TCP.
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "mbasic/common/log.hpp"
#include "mbasic/encoder/command_line.hpp"
#include "mbasic/protocol.hpp"
#include "mbasic/transport/capture.hpp"
#include "mbasic/transport/control_channel.hpp"
#include "mbasic/transport/media_socket.hpp"

namespace mbasic::encoder {

struct SendingSettings {
  protocol::CodecSettings codec;  // --quant, --rd-lambda, --codec-version, --key-interval, --profile
  std::size_t frames_per_packet = 1;
  double rate_kbps = 0;         // --rate-kbps (0: a fixed step)
  double describe_every_s = 0;  // --describe-every, resolved (0: never)
  double carousel_kbps = 0;     // --carousel-kbps (0: no carousel)
  std::string record;           // --record FILE.pcapng
  std::optional<std::uint64_t> first_sequence;
  // describe_every: --describe-every, or (-1) the key interval when the stream goes to a relay.
  static SendingSettings from(const EncoderOptions& o, bool to_relays);
};

// --frames-per-packet N: the coded frames wait until N are there (a key frame starts a
// datagram of its own, so a decoder that lost the stream resumes from one datagram), then
// travel joined in one datagram stamped with the first one's timestamp.
class StreamSender {
 public:
  // The stream's description in band (--describe-every): its fragments, sent before a key
  // frame once `every_us` has passed since the last.
  struct InBand {
    std::vector<std::vector<std::uint8_t>> fragments;
    protocol::SessionNonce nonce{};
    std::int64_t every_us = 0;  // 0: never
    std::int64_t slack_us = 0;  // half a key interval: key frames a little early still carry one
    // The neutral frame's carousel (--carousel-kbps): its fragments one at a time, round and round.
    std::vector<std::vector<std::uint8_t>> carousel;
    std::int64_t carousel_every_us = 0;
  };
  StreamSender(const Logger& logger, protocol::FrameEncoder& encoder, protocol::PacketSealer& sealer,
               transport::MediaSender& sender, transport::ControlServer& server, transport::PcapngWriter* recorder,
               std::optional<protocol::RateController> rate, std::size_t frames_per_packet, InBand in_band)
      : logger_(logger),
        encoder_(encoder),
        sealer_(sealer),
        sender_(sender),
        server_(server),
        recorder_(recorder),
        rate_(rate),
        frames_per_packet_(frames_per_packet),
        in_band_(std::move(in_band)) {}

  // Codes one frame's points (nothing goes out while no decoder is there) and sends when a
  // datagram is full. Returns the JSON lines of the frames whose fate is now known (this
  // one's, or none while it waits; a full datagram's, all of them).
  std::vector<nlohmann::json> send(const FeaturePointSet& points, std::uint32_t ts90k, nlohmann::json line);
  // Sends what waits (the run's end, a key frame, the last decoder gone); the lines of the
  // frames it held.
  std::vector<nlohmann::json> flush();
  std::uint64_t sent() const { return sent_; }
  std::uint64_t datagrams() const { return datagrams_; }
  std::uint64_t payload_bytes() const { return payload_bytes_; }
  std::uint64_t wire_bytes() const { return wire_bytes_; }
  std::uint64_t description_datagrams() const { return description_datagrams_; }
  std::uint64_t description_bytes() const { return description_bytes_; }  // the carousel's too
  std::uint64_t carousel_datagrams() const { return carousel_datagrams_; }

 private:
  // The description's datagrams, when one is due, right before a key frame's: a viewer
  // that has just joined starts with the next datagram. Counted in the wire's bytes.
  void describe(std::uint32_t ts90k);
  // The carousel's next fragment, when due (after a frame's datagram: it never delays one).
  void turn_carousel(std::uint32_t ts90k);
  void record(const std::vector<std::uint8_t>& datagram);

  const Logger& logger_;
  protocol::FrameEncoder& encoder_;
  protocol::PacketSealer& sealer_;
  transport::MediaSender& sender_;
  transport::ControlServer& server_;
  transport::PcapngWriter* recorder_;
  std::optional<protocol::RateController> rate_;  // --rate-kbps
  std::size_t frames_per_packet_;
  std::vector<protocol::EncodedFrame> pending_;
  std::vector<nlohmann::json> pending_lines_;  // their JSON lines, each with its ts90k
  bool sending_fails_ = false;                 // the last send failed
  InBand in_band_;
  std::optional<std::int64_t> last_description_us_, carousel_due_us_;
  std::size_t carousel_next_ = 0;
  std::uint64_t carousel_datagrams_ = 0;
  std::uint64_t sent_ = 0, datagrams_ = 0, payload_bytes_ = 0, wire_bytes_ = 0, description_datagrams_ = 0,
                description_bytes_ = 0;
};

// The sending stage as the pipeline holds it: the seal, the recording, the sender over them.
struct Sending {
  std::unique_ptr<protocol::PacketSealer> sealer;
  std::unique_ptr<transport::PcapngWriter> recorder;  // --record
  std::unique_ptr<StreamSender> stream;
};
// The session's sealer (its key derived from the pre-shared one), the recording, the rate
// control and the in-band parts; the stream position told to `server`. Errors carry the exit
// code (daemon.hpp's table) in `code`.
Result<Sending> start_sending(const SendingSettings& s, const transport::ControlServer::Config& cfg,
                              const std::optional<protocol::Key>& psk, protocol::FrameEncoder& encoder,
                              transport::MediaSender& sender, transport::ControlServer& server, const Logger& logger,
                              int& code);

// The in-band parts of the session `cfg` (the description's fragments, the carousel's), as the
// settings ask; a carousel without a neutral frame is left out with a warning.
Result<StreamSender::InBand> in_band_of(const SendingSettings& s, const transport::ControlServer::Config& cfg,
                                        const Logger& logger);

// --record FILE: a pcapng of every datagram sent, the session described in its header, with
// the extended sequence number of the first one (`next_extended`).
Result<std::unique_ptr<transport::PcapngWriter>> open_recording(const std::string& path,
                                                                const transport::ControlServer::Config& cfg,
                                                                std::uint64_t next_extended);

}  // namespace mbasic::encoder
