#include "roster.hpp"

#include <algorithm>

namespace mbasic::encoder {

transport::ControlServer::Callbacks DecoderRoster::callbacks() {
  transport::ControlServer::Callbacks cb;
  cb.on_established = [this](const transport::Endpoint& peer, std::optional<transport::Endpoint> media_to) {
    established_.push_back(peer);
    // Multicast: the decoder joins the group (SessionParams name it); no unicast copy, and
    // its key frame once it says it has joined (on_ready).
    if (media_to && !group_) sender_.add_destination(*media_to);
    if (!group_) encoder_.request_key_frame();  // the newcomer starts exact at once
    logger_.log(LogLevel::info, "decoder %s connected, media to %s", peer.to_string().c_str(),
                group_ ? group_->to_string().c_str() : (media_to ? media_to->to_string().c_str() : "(none)"));
  };
  cb.on_closed = [this](const transport::Endpoint& peer, std::optional<transport::Endpoint> media_to,
                        const Error& why) {
    const bool was_decoder = std::find(established_.begin(), established_.end(), peer) != established_.end();
    if (media_to && !group_) sender_.remove_destination(*media_to);
    forget(established_, peer);
    forget(ready_, peer);
    if (was_decoder) logger_.log(LogLevel::info, "decoder %s left: %s", peer.to_string().c_str(), why.message.c_str());
    else refused(peer, why);
  };
  cb.on_refused = [this](const transport::Endpoint& peer, const Error& why) { refused(peer, why); };
  cb.on_key_frame_request = [this](const transport::Endpoint&) {
    ++key_requests_;
    encoder_.request_key_frame();
  };
  cb.on_ready = [this](const transport::Endpoint& peer) {
    ready_.push_back(peer);
    if (group_) encoder_.request_key_frame();
    logger_.log(LogLevel::info, "decoder %s ready", peer.to_string().c_str());
  };
  cb.on_report = [this](const transport::Endpoint&, const protocol::ReceiverReport& r) {
    ++reports_;
    last_report_ = r;
  };
  return cb;
}

void DecoderRoster::refused(const transport::Endpoint& peer, const Error& why) {
  ++refused_;
  const auto now = std::chrono::steady_clock::now();
  if (now - refused_logged_at_ < kRefusedLogInterval) {
    ++refused_unlogged_;
    return;
  }
  if (refused_unlogged_ > 0)
    logger_.log(LogLevel::warn, "control connection from %s refused: %s (and %llu more since the last such line)",
                peer.to_string().c_str(), why.message.c_str(), static_cast<unsigned long long>(refused_unlogged_));
  else
    logger_.log(LogLevel::warn, "control connection from %s refused: %s", peer.to_string().c_str(),
                why.message.c_str());
  refused_logged_at_ = now;
  refused_unlogged_ = 0;
}

}  // namespace mbasic::encoder
