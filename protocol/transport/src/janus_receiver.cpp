// A Janus mountpoint's viewer through GStreamer's webrtcbin: Janus offers (its candidates in
// the SDP), webrtcbin answers once its own candidates are gathered (no trickle), the data
// channel's messages go to the caller's io_context. webrtcbin runs its operations on its own
// threads, so its promises are waited on here and no GLib main loop is needed; a thread keeps
// the Janus session alive.
#include <atomic>
#include <chrono>
#include <mutex>
#include <thread>
#include <vector>

#include <boost/asio/post.hpp>

#define GST_USE_UNSTABLE_API  // webrtcbin's data channel API
#include <gst/gst.h>
#include <gst/sdp/sdp.h>
#include <gst/webrtc/webrtc.h>

#include "mbasic/transport/janus.hpp"

namespace mbasic::transport {
namespace {

// Janus's session timeout is 60 s; more often than needed, so a Janus gone is noticed soon.
constexpr auto kKeepAlive = std::chrono::seconds(5);
constexpr auto kRetry = std::chrono::seconds(2);  // --reconnect: between two tries to watch again
constexpr auto kGatherTimeout = std::chrono::seconds(10);
constexpr auto kOfferTimeout = std::chrono::seconds(10);
constexpr auto kOpenTimeout = std::chrono::seconds(10);

// A reply of a webrtcbin promise, waited for; null if it did not answer.
GstStructure* wait_reply(GstPromise* p) {
  if (gst_promise_wait(p) != GST_PROMISE_RESULT_REPLIED) return nullptr;
  return const_cast<GstStructure*>(gst_promise_get_reply(p));
}

}  // namespace

struct JanusReceiver::Impl {
  boost::asio::io_context& io;
  JanusApi api;
  JanusOptions options;
  Handler on_datagram;
  FailureHandler on_failure;
  NoticeHandler on_notice;
  std::string session_path, handle_path;
  GstElement* pipeline = nullptr;
  GstElement* webrtc = nullptr;
  std::vector<GstWebRTCDataChannel*> channels;
  std::mutex channels_mutex;
  std::thread keepalive;
  std::atomic<bool> stopping{false}, failed{false}, broken{false};

  Impl(boost::asio::io_context& i, JanusApi a, JanusOptions o, Handler d, FailureHandler f, NoticeHandler n)
      : io(i),
        api(std::move(a)),
        options(std::move(o)),
        on_datagram(std::move(d)),
        on_failure(std::move(f)),
        on_notice(std::move(n)) {}

  ~Impl() { shut_down(); }

  // A lost subscription: watched again by the keep-alive thread (--reconnect), or the end.
  void fail(const std::string& why) {
    if (stopping) return;
    if (options.resubscribe) {
      if (!broken.exchange(true)) notify(why + "; watching again every " + std::to_string(kRetry.count()) + " s");
      return;
    }
    if (failed.exchange(true)) return;
    boost::asio::post(io, [this, why] {
      if (!stopping) on_failure(make_error(ErrorCode::unavailable, why));
    });
  }
  void notify(const std::string& what) {
    boost::asio::post(io, [this, what] {
      if (!stopping && on_notice) on_notice(what);
    });
  }

  static void on_message(GstWebRTCDataChannel*, GBytes* data, gpointer self) {
    auto* impl = static_cast<Impl*>(self);
    if (impl->stopping) return;
    gsize size = 0;
    const auto* bytes = static_cast<const std::uint8_t*>(g_bytes_get_data(data, &size));
    std::vector<std::uint8_t> copy(bytes, bytes + size);
    boost::asio::post(impl->io, [impl, copy = std::move(copy)] {
      if (!impl->stopping) impl->on_datagram(copy);
    });
  }

  void watch_channel(GstWebRTCDataChannel* ch) {
    g_signal_connect(ch, "on-message-data", G_CALLBACK(&Impl::on_message), this);
    std::lock_guard lock(channels_mutex);
    channels.push_back(GST_WEBRTC_DATA_CHANNEL(g_object_ref(ch)));
  }

  static void on_data_channel(GstElement*, GstWebRTCDataChannel* ch, gpointer self) {
    static_cast<Impl*>(self)->watch_channel(ch);
  }

  static void on_connection_state(GstElement* w, GParamSpec*, gpointer self) {
    GstWebRTCPeerConnectionState st{};
    g_object_get(w, "connection-state", &st, nullptr);
    if (st == GST_WEBRTC_PEER_CONNECTION_STATE_FAILED)
      static_cast<Impl*>(self)->fail("Janus: the peer connection failed");
  }

  Result<void> subscribe() {
    session_path.clear();
    handle_path.clear();
    auto created = api.post("", {{"janus", "create"}});
    if (!created) return created.error();
    session_path = "/" + std::to_string((*created)["data"]["id"].get<std::uint64_t>());
    auto attached = api.post(session_path, {{"janus", "attach"}, {"plugin", "janus.plugin.streaming"}});
    if (!attached) return attached.error();
    handle_path = session_path + "/" + std::to_string((*attached)["data"]["id"].get<std::uint64_t>());
    nlohmann::json watch = {{"request", "watch"}, {"id", options.mountpoint}};
    if (!options.pin.empty()) watch["pin"] = options.pin;
    if (auto w = api.post(handle_path, {{"janus", "message"}, {"body", watch}}); !w) return w.error();
    // The offer comes as an event.
    std::optional<std::string> offer;
    const auto until = std::chrono::steady_clock::now() + kOfferTimeout;
    while (!offer && std::chrono::steady_clock::now() < until) {
      auto ev = api.poll(session_path);
      if (!ev) return ev.error();
      if (ev->value("janus", "") != "event") continue;
      if (const auto* err = ev->contains("plugindata") ? &(*ev)["plugindata"]["data"] : nullptr;
          err && err->contains("error"))
        return make_error(ErrorCode::unavailable, "Janus refused to show mountpoint " +
                                                      std::to_string(options.mountpoint) + ": " +
                                                      (*err)["error"].get<std::string>());
      if (ev->contains("jsep")) offer = (*ev)["jsep"]["sdp"].get<std::string>();
    }
    if (!offer)
      return make_error(ErrorCode::unavailable,
                        "Janus sent no offer for mountpoint " + std::to_string(options.mountpoint));
    auto answer = answer_offer(*offer);
    if (!answer) return answer.error();
    auto started = api.post(
        handle_path,
        {{"janus", "message"}, {"body", {{"request", "start"}}}, {"jsep", {{"type", "answer"}, {"sdp", *answer}}}});
    if (!started) return started.error();
    // Receiving once a channel is open (ICE, DTLS and SCTP done): what comes before is lost.
    const auto open_by = std::chrono::steady_clock::now() + kOpenTimeout;
    while (!channel_open()) {
      if (std::chrono::steady_clock::now() > open_by)
        return make_error(ErrorCode::unavailable, "Janus: the data channel did not open in 10 s");
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return {};
  }

  bool channel_open() {
    std::lock_guard lock(channels_mutex);
    for (auto* ch : channels) {
      GstWebRTCDataChannelState st{};
      g_object_get(ch, "ready-state", &st, nullptr);
      if (st == GST_WEBRTC_DATA_CHANNEL_STATE_OPEN) return true;
    }
    return false;
  }

  // The offer set, our channel opened (unordered, no retransmits), the answer with its
  // candidates gathered.
  Result<std::string> answer_offer(const std::string& sdp_text) {
    pipeline = gst_pipeline_new(nullptr);
    webrtc = gst_element_factory_make("webrtcbin", nullptr);
    if (!pipeline || !webrtc)
      return make_error(ErrorCode::unavailable,
                        "GStreamer has no webrtcbin (Debian: gstreamer1.0-plugins-bad, gstreamer1.0-nice)");
    g_object_set(webrtc, "bundle-policy", GST_WEBRTC_BUNDLE_POLICY_MAX_BUNDLE, nullptr);
    gst_bin_add(GST_BIN(pipeline), webrtc);
    g_signal_connect(webrtc, "on-data-channel", G_CALLBACK(&Impl::on_data_channel), this);
    g_signal_connect(webrtc, "notify::connection-state", G_CALLBACK(&Impl::on_connection_state), this);
    if (gst_element_set_state(pipeline, GST_STATE_PLAYING) == GST_STATE_CHANGE_FAILURE)
      return make_error(ErrorCode::unavailable, "webrtcbin would not start");
    GstSDPMessage* sdp = nullptr;
    gst_sdp_message_new_from_text(sdp_text.c_str(), &sdp);
    if (!sdp) return make_error(ErrorCode::malformed_packet, "Janus's offer is not SDP");
    GstWebRTCSessionDescription* offer = gst_webrtc_session_description_new(GST_WEBRTC_SDP_TYPE_OFFER, sdp);
    GstPromise* p = gst_promise_new();
    g_signal_emit_by_name(webrtc, "set-remote-description", offer, p);
    gst_promise_wait(p);
    gst_promise_unref(p);
    gst_webrtc_session_description_free(offer);
    GstStructure* opts = gst_structure_new("application/data-channel", "ordered", G_TYPE_BOOLEAN, FALSE,
                                           "max-retransmits", G_TYPE_INT, 0, nullptr);
    GstWebRTCDataChannel* ours = nullptr;
    g_signal_emit_by_name(webrtc, "create-data-channel", "JanusDataChannel", opts, &ours);
    gst_structure_free(opts);
    if (ours) {
      watch_channel(ours);
      g_object_unref(ours);
    }
    p = gst_promise_new();
    g_signal_emit_by_name(webrtc, "create-answer", nullptr, p);
    GstStructure* reply = wait_reply(p);
    GstWebRTCSessionDescription* answer = nullptr;
    if (reply) gst_structure_get(reply, "answer", GST_TYPE_WEBRTC_SESSION_DESCRIPTION, &answer, nullptr);
    gst_promise_unref(p);
    if (!answer) return make_error(ErrorCode::unavailable, "webrtcbin made no answer to Janus's offer");
    p = gst_promise_new();
    g_signal_emit_by_name(webrtc, "set-local-description", answer, p);
    gst_promise_wait(p);
    gst_promise_unref(p);
    gst_webrtc_session_description_free(answer);
    const auto until = std::chrono::steady_clock::now() + kGatherTimeout;
    for (;;) {
      GstWebRTCICEGatheringState st{};
      g_object_get(webrtc, "ice-gathering-state", &st, nullptr);
      if (st == GST_WEBRTC_ICE_GATHERING_STATE_COMPLETE) break;
      if (std::chrono::steady_clock::now() > until)
        return make_error(ErrorCode::unavailable, "webrtcbin: candidates not gathered in 10 s");
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    GstWebRTCSessionDescription* local = nullptr;
    g_object_get(webrtc, "local-description", &local, nullptr);
    if (!local) return make_error(ErrorCode::unavailable, "webrtcbin: no local description");
    gchar* text = gst_sdp_message_as_text(local->sdp);
    std::string out(text);
    g_free(text);
    gst_webrtc_session_description_free(local);
    return out;
  }

  void keep_alive() {
    auto last = std::chrono::steady_clock::now();
    while (!stopping) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (broken) {
        teardown();
        for (auto until = std::chrono::steady_clock::now() + kRetry;
             !stopping && std::chrono::steady_clock::now() < until;)
          std::this_thread::sleep_for(std::chrono::milliseconds(100));
        if (stopping) break;
        if (auto again = subscribe(); again) {
          broken = false;
          notify("watching mountpoint " + std::to_string(options.mountpoint) + " again");
        }
        last = std::chrono::steady_clock::now();
        continue;
      }
      if (std::chrono::steady_clock::now() - last < kKeepAlive) continue;
      last = std::chrono::steady_clock::now();
      if (auto k = api.post(session_path, {{"janus", "keepalive"}}); !k) fail(k.error().message);
    }
  }

  void shut_down() {
    stopping = true;
    if (keepalive.joinable()) keepalive.join();
    teardown();
  }

  // The peer connection and the Janus session gone (a failure's, or the end's).
  void teardown() {
    {
      std::lock_guard lock(channels_mutex);
      for (auto* ch : channels) {
        g_signal_handlers_disconnect_by_data(ch, this);
        g_object_unref(ch);
      }
      channels.clear();
    }
    if (pipeline) {
      g_signal_handlers_disconnect_by_data(webrtc, this);
      gst_element_set_state(pipeline, GST_STATE_NULL);
      gst_object_unref(pipeline);
      pipeline = webrtc = nullptr;
    }
    if (!session_path.empty()) {
      (void)api.post(session_path, {{"janus", "destroy"}});
      session_path.clear();
    }
  }
};

Result<std::unique_ptr<JanusReceiver>> JanusReceiver::start(boost::asio::io_context& io, const JanusOptions& o,
                                                            Handler on_datagram, FailureHandler on_failure,
                                                            NoticeHandler on_notice) {
  auto api = JanusApi::parse(o);
  if (!api) return api.error();
  if (!gst_is_initialized()) gst_init(nullptr, nullptr);
  auto impl = std::make_unique<Impl>(io, *api, o, std::move(on_datagram), std::move(on_failure), std::move(on_notice));
  if (auto s = impl->subscribe(); !s) return s.error();
  Impl* raw = impl.get();
  impl->keepalive = std::thread([raw] { raw->keep_alive(); });
  return std::unique_ptr<JanusReceiver>(new JanusReceiver(std::move(impl)));
}

JanusReceiver::JanusReceiver(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
JanusReceiver::~JanusReceiver() = default;
void JanusReceiver::stop() {
  if (impl_) impl_->shut_down();
}

}  // namespace mbasic::transport
