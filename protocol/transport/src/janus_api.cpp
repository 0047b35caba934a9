// Janus's HTTP API as a blocking client (Boost.Beast): a transaction id and the API secret in
// every request, Janus's own errors turned into ours.
#include <fstream>
#include <random>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>

#include "mbasic/transport/janus.hpp"

namespace mbasic::transport {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;

constexpr auto kRequestTimeout = std::chrono::seconds(10);
constexpr auto kPollTimeout = std::chrono::seconds(40);  // Janus answers a long poll within 30 s
constexpr std::size_t kMaxAnswerBytes = 1 << 20;

std::string transaction_id() {
  static thread_local std::mt19937_64 rng{std::random_device{}()};
  return std::to_string(rng());
}

}  // namespace

Result<JanusOptions> read_janus_secrets(const std::string& path, JanusOptions base) {
  std::ifstream in(path);
  if (!in) return make_error(ErrorCode::io_error, "Janus secrets " + path + ": cannot be read");
  for (std::string line; std::getline(in, line);) {
    const auto eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key == "API_SECRET") base.api_secret = value;
    else if (key == "PIN") base.pin = value;
  }
  return base;
}

Result<JanusApi> JanusApi::parse(const JanusOptions& o) {
  constexpr std::string_view scheme = "http://";
  if (o.url.rfind(scheme, 0) != 0)
    return make_error(ErrorCode::invalid_argument,
                      "--janus " + o.url + ": an http:// URL of Janus's API (https is a proxy's job)");
  const std::string rest = o.url.substr(scheme.size());
  const auto slash = rest.find('/');
  const std::string authority = rest.substr(0, slash);
  JanusApi api;
  api.base_ = slash == std::string::npos ? "/janus" : rest.substr(slash);
  while (api.base_.size() > 1 && api.base_.back() == '/') api.base_.pop_back();
  const auto colon = authority.rfind(':');
  const bool bracketed = !authority.empty() && authority.front() == '[';
  if (colon != std::string::npos && (!bracketed || authority[colon - 1] == ']')) {
    api.host_ = authority.substr(0, colon);
    api.port_ = authority.substr(colon + 1);
  } else {
    api.host_ = authority;
    api.port_ = "80";
  }
  if (bracketed && api.host_.size() > 2) api.host_ = api.host_.substr(1, api.host_.size() - 2);
  if (api.host_.empty() || api.port_.empty() || api.port_.find_first_not_of("0123456789") != std::string::npos)
    return make_error(ErrorCode::invalid_argument, "--janus " + o.url + ": needs a host and a numeric port");
  api.secret_ = o.api_secret;
  return api;
}

Result<nlohmann::json> JanusApi::request(const std::string& method, const std::string& target,
                                         const std::string& body) const {
  try {
    asio::io_context io;
    beast::tcp_stream stream(io);
    asio::ip::tcp::resolver resolver(io);
    stream.expires_after(kRequestTimeout);
    stream.connect(resolver.resolve(host_, port_));
    http::request<http::string_body> req{method == "GET" ? http::verb::get : http::verb::post, target, 11};
    req.set(http::field::host, host_);
    req.set(http::field::content_type, "application/json");
    req.body() = body;
    req.prepare_payload();
    http::write(stream, req);
    stream.expires_after(method == "GET" ? kPollTimeout : kRequestTimeout);
    beast::flat_buffer buffer;
    http::response_parser<http::string_body> parser;
    parser.body_limit(kMaxAnswerBytes);
    http::read(stream, buffer, parser);
    beast::error_code ec;
    stream.socket().shutdown(asio::ip::tcp::socket::shutdown_both, ec);
    const auto& res = parser.get();
    if (res.result() != http::status::ok)
      return make_error(ErrorCode::unavailable,
                        "Janus at " + host_ + ":" + port_ + ": HTTP " + std::to_string(res.result_int()));
    auto j = nlohmann::json::parse(res.body(), nullptr, false);
    if (j.is_discarded() || !j.is_object())
      return make_error(ErrorCode::malformed_packet, "Janus: an answer that is not a JSON object");
    if (j.value("janus", "") == "error")
      return make_error(ErrorCode::unavailable,
                        "Janus refused: " + j.value("/error/reason"_json_pointer, std::string("no reason")));
    return j;
  } catch (const std::exception& e) {
    return make_error(ErrorCode::unavailable, "Janus at " + host_ + ":" + port_ + ": " + e.what());
  }
}

Result<nlohmann::json> JanusApi::post(const std::string& path, nlohmann::json body) const {
  body["transaction"] = transaction_id();
  if (!secret_.empty()) body["apisecret"] = secret_;
  return request("POST", base_ + path, body.dump());
}

Result<nlohmann::json> JanusApi::poll(const std::string& session_path) const {
  std::string target = base_ + session_path + "?maxev=1";
  if (!secret_.empty()) target += "&apisecret=" + secret_;
  return request("GET", target, "");
}

}  // namespace mbasic::transport
