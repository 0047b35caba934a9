#include "sending.hpp"

#include <chrono>

#include "mbasic/common/clock.hpp"

namespace mbasic::encoder {

SendingSettings SendingSettings::from(const EncoderOptions& o, bool to_relays) {
  SendingSettings s;
  s.codec.quant_step_px = o.quant_step;
  s.codec.rd_lambda = o.rd_lambda;
  s.codec.version = o.codec_version;
  s.codec.key_interval_s = o.key_interval_s;
  s.codec.profile = o.profile;
  s.frames_per_packet = static_cast<std::size_t>(o.frames_per_packet);
  s.rate_kbps = o.rate_kbps;
  s.describe_every_s = o.describe_every_s >= 0 ? o.describe_every_s : (to_relays ? o.key_interval_s : 0.0);
  s.carousel_kbps = o.carousel_kbps;
  s.record = o.record;
  s.first_sequence = o.first_sequence;
  return s;
}

std::vector<nlohmann::json> StreamSender::send(const FeaturePointSet& points, std::uint32_t ts90k,
                                               nlohmann::json line) {
  const protocol::Frame frame{points, ts90k};
  auto e = encoder_.encode(frame);
  if (!e) {
    logger_.log(LogLevel::error, "%s", e.error().message.c_str());
    return {std::move(line)};
  }
  // --rate-kbps: every coded frame counts (the codec's state moves on with no decoder too).
  if (rate_)
    if (auto step = rate_->on_frame(e->bytes.size(), ts90k / double(protocol::kRtpClockHz),
                                    e->type == protocol::FrameType::key)) {
      (void)encoder_.set_quant_step(*step);  // on the grid and in range by construction
      logger_.log(LogLevel::debug, "rate control: %.2f kbit/s measured, step %.4f px from the next key frame",
                  rate_->measured_kbps(), *step);
    }
  line["quant_step_px"] = encoder_.quant_step_px();
  std::vector<nlohmann::json> done;
  if (sender_.destination_count() == 0) {
    done = flush();  // what waited goes; this frame reaches nobody
    done.push_back(std::move(line));
    return done;
  }
  // The state after this frame, for the harness's exactness check (it moves on before the
  // frame leaves).
  line["key"] = e->type == protocol::FrameType::key;
  line["state_hash"] = encoder_.state_hash();
  if (e->type == protocol::FrameType::key) done = flush();
  pending_.push_back(std::move(*e));
  pending_lines_.push_back(std::move(line));
  if (pending_.size() >= frames_per_packet_) {
    auto sent = flush();
    done.insert(done.end(), std::make_move_iterator(sent.begin()), std::make_move_iterator(sent.end()));
  }
  return done;
}

std::vector<nlohmann::json> StreamSender::flush() {
  std::vector<nlohmann::json> lines = std::move(pending_lines_);
  pending_lines_.clear();
  if (pending_.empty()) return lines;
  const bool key = pending_.front().type == protocol::FrameType::key;
  const auto ts90k = lines.front().at("ts90k").get<std::uint32_t>();  // the first frame's capture time
  auto payload = protocol::join_frames(pending_);
  std::size_t frames = pending_.size();
  pending_.clear();
  if (!payload) {
    logger_.log(LogLevel::error, "%s", payload.error().message.c_str());
    return lines;
  }
  if (key) describe(ts90k);
  auto datagram = sealer_.seal(*payload, ts90k, key);
  server_.set_stream_position(sealer_.next_extended_sequence());
  // The encoder's share of the latency ends as the datagram goes to the kernel: stamped
  // before the call, since the decoder's process may run (and finish the frame) before
  // this one is scheduled again after it.
  const std::int64_t sending_us = steady_now_us();
  auto sent_ok = datagram ? sender_.send(*datagram) : Result<void>(datagram.error());
  // The first failure of a run of them is worth a line (an unreachable group, a decoder
  // gone); the summary counts them all.
  if (!sent_ok && !sending_fails_) logger_.log(LogLevel::warn, "%s", sent_ok.error().message.c_str());
  sending_fails_ = !sent_ok;
  if (!sent_ok) return lines;
  record(*datagram);
  turn_carousel(ts90k);
  sent_ += frames;
  ++datagrams_;
  payload_bytes_ += payload->size();
  wire_bytes_ += datagram->size();
  for (auto& l : lines) {
    l["sent_us"] = sending_us;
    l["sent"] = true;
  }
  return lines;
}

void StreamSender::describe(std::uint32_t ts90k) {
  if (in_band_.every_us <= 0 || in_band_.fragments.empty()) return;
  const std::int64_t now = steady_now_us();
  if (last_description_us_ && now - *last_description_us_ < in_band_.every_us - in_band_.slack_us) return;
  last_description_us_ = now;
  for (const auto& f : in_band_.fragments) {
    auto d = sealer_.seal_description(f, ts90k, in_band_.nonce);
    if (!d) {
      logger_.log(LogLevel::error, "%s", d.error().message.c_str());
      return;
    }
    server_.set_stream_position(sealer_.next_extended_sequence());
    if (!sender_.send(*d)) return;  // the frame's own send will say why
    record(*d);
    ++datagrams_;
    ++description_datagrams_;
    wire_bytes_ += d->size();
    description_bytes_ += d->size();
  }
}

void StreamSender::turn_carousel(std::uint32_t ts90k) {
  if (in_band_.carousel.empty()) return;
  const std::int64_t now = steady_now_us();
  if (carousel_due_us_ && now < *carousel_due_us_) return;
  carousel_due_us_ = now + in_band_.carousel_every_us;
  auto d = sealer_.seal_description(in_band_.carousel[carousel_next_], ts90k, in_band_.nonce);
  if (!d) return;
  carousel_next_ = (carousel_next_ + 1) % in_band_.carousel.size();
  server_.set_stream_position(sealer_.next_extended_sequence());
  if (!sender_.send(*d)) return;
  record(*d);
  ++datagrams_;
  ++carousel_datagrams_;
  wire_bytes_ += d->size();
  description_bytes_ += d->size();
}

void StreamSender::record(const std::vector<std::uint8_t>& datagram) {
  if (!recorder_) return;
  const auto wall =
      std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::system_clock::now().time_since_epoch());
  for (const auto& to : sender_.destinations())
    (void)recorder_->write_udp(wall.count(), sender_.local_endpoint(), to, datagram);
}

Result<std::unique_ptr<transport::PcapngWriter>> open_recording(const std::string& path,
                                                                const transport::ControlServer::Config& cfg,
                                                                std::uint64_t next_extended) {
  transport::SessionDescription sd;
  sd.ssrc = cfg.params.ssrc;
  sd.payload_type = cfg.params.payload_type;
  sd.secure = cfg.params.secure;
  sd.encoder_nonce = cfg.nonce;
  sd.camera = cfg.calibration;
  sd.stream_position = next_extended;
  sd.profile = cfg.params.profile;
  sd.tag_bytes = cfg.params.tag_bytes;
  return transport::PcapngWriter::create(path, transport::describe_session(sd));
}

Result<StreamSender::InBand> in_band_of(const SendingSettings& s, const transport::ControlServer::Config& cfg,
                                        const Logger& logger) {
  StreamSender::InBand in_band;
  if (s.describe_every_s > 0) {
    auto fragments = protocol::fragment_description(protocol::serialize_description({cfg.params, cfg.calibration}),
                                                    protocol::DescriptionKind::session, 1);
    if (!fragments) return fragments.error();
    in_band.fragments = std::move(*fragments);
    in_band.every_us = static_cast<std::int64_t>(s.describe_every_s * 1e6);
    in_band.slack_us = static_cast<std::int64_t>(s.codec.key_interval_s * 1e6 / 2);
  }
  in_band.nonce = cfg.nonce;
  if (s.carousel_kbps > 0) {
    auto carousel = cfg.calibration.jpeg.empty()
                        ? Result<std::vector<std::vector<std::uint8_t>>>(make_error(
                              ErrorCode::unavailable,
                              "there is no neutral frame (--no-neutral-frame, or no face in the calibration)"))
                        : protocol::fragment_description(protocol::serialize_neutral_frame(cfg.calibration),
                                                         protocol::DescriptionKind::neutral_frame, 1);
    if (carousel) {
      in_band.carousel = std::move(*carousel);
      // A datagram's bits at the rate asked: the time between two fragments.
      in_band.carousel_every_us =
          static_cast<std::int64_t>(protocol::kMaxDatagramBytes * 8 / (s.carousel_kbps * 1000) * 1e6);
      logger.log(LogLevel::info, "neutral frame in band: %zu fragments, one every %.2f s (%.1f s a round)",
                 in_band.carousel.size(), in_band.carousel_every_us / 1e6,
                 in_band.carousel.size() * in_band.carousel_every_us / 1e6);
    } else {
      logger.log(LogLevel::warn, "no neutral frame in band: %s", carousel.error().message.c_str());
    }
  }
  return in_band;
}

Result<Sending> start_sending(const SendingSettings& s, const transport::ControlServer::Config& cfg,
                              const std::optional<protocol::Key>& psk, protocol::FrameEncoder& encoder,
                              transport::MediaSender& sender, transport::ControlServer& server, const Logger& logger,
                              int& code) {
  Sending out;
  const std::uint32_t ssrc = cfg.params.ssrc;
  out.sealer = std::make_unique<protocol::PacketSealer>(
      cfg.params.secure ? std::optional<protocol::Key>(protocol::derive_media_key(*psk, cfg.nonce, ssrc))
                        : std::nullopt,
      ssrc, s.first_sequence.value_or(protocol::random_u32() & 0xFFFFu), cfg.params.payload_type, cfg.params.tag_bytes);
  // Decoders learn where the stream is from the control channel (StreamPosition): after an
  // outage longer than a sequence cycle, or joining a stream past its first.
  server.set_stream_position(out.sealer->next_extended_sequence());
  if (!s.record.empty()) {
    auto w = open_recording(s.record, cfg, out.sealer->next_extended_sequence());
    if (!w) return code = 6, w.error();
    out.recorder = std::move(*w);
  }
  std::optional<protocol::RateController> rate;
  if (s.rate_kbps > 0) {
    protocol::RateControlSettings rs;
    rs.target_kbps = s.rate_kbps;
    auto rc = protocol::RateController::create(rs, s.codec.quant_step_px);
    if (!rc) return code = 2, rc.error();
    rate = *rc;
  }
  auto in_band = in_band_of(s, cfg, logger);
  if (!in_band) return code = 2, in_band.error();
  out.stream = std::make_unique<StreamSender>(logger, encoder, *out.sealer, sender, server, out.recorder.get(), rate,
                                              s.frames_per_packet, std::move(*in_band));
  return out;
}

}  // namespace mbasic::encoder
