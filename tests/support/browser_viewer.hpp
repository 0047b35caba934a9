#pragma once
// The browser viewer (decoder/web) in headless Chromium, for the tests and the benchmark: its
// page served by its own serve.py, each page's report lines (the frames it decoded, as the
// desktop decoder's --params-out writes them; its summary last) in DIR/NAME.jsonl. Chromium
// runs as root with --no-sandbox, WebGL 2 on SwiftShader, and its host candidates as plain
// addresses (Janus cannot resolve mDNS names).
#include <chrono>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "process.hpp"
#include "stream_lines.hpp"

namespace mbasic::testing {

struct WebServer {
  std::unique_ptr<Process> process;
  std::string base_url;  // http://127.0.0.1:PORT/
  std::string report_dir;
};

// serve.py on the build's web folder; its reports under report_dir.
inline WebServer start_web_server(const std::string& web_dir, std::uint16_t port, const std::string& report_dir) {
  std::filesystem::create_directories(report_dir);
  WebServer s;
  s.report_dir = report_dir;
  s.base_url = "http://127.0.0.1:" + std::to_string(port) + "/";
  s.process = std::make_unique<Process>("/usr/bin/python3",
                                        std::vector<std::string>{web_dir + "/serve.py", "--dir", web_dir, "--port",
                                                                 std::to_string(port), "--report-dir", report_dir});
  (void)s.process->wait_for_err("serving", std::chrono::seconds(10));
  return s;
}

struct PageOptions {
  std::string key_hex, janus_url, pin, api_secret, mode = "phong";
  int mountpoint = 1, frames = 0, snapshot = 0;
  std::string delay;  // the reorder buffer's &delay= (empty: the page's default)
};

// One headless Chromium on the page, its report lines to report_dir/name.jsonl.
inline std::unique_ptr<Process> start_browser(const WebServer& server, const std::string& name, const PageOptions& o) {
  const std::string profile = (scratch_dir() / ("chromium_" + name)).string();
  std::filesystem::remove_all(profile);
  const std::string url = server.base_url + "index.html#key=" + o.key_hex + "&janus=" + o.janus_url +
                          "&mountpoint=" + std::to_string(o.mountpoint) + "&pin=" + o.pin + "&secret=" + o.api_secret +
                          "&mode=" + o.mode + "&report=/report/" + name + "&frames=" + std::to_string(o.frames) +
                          "&snapshot=" + std::to_string(o.snapshot) + (o.delay.empty() ? "" : "&delay=" + o.delay);
  return std::make_unique<Process>(
      "/usr/bin/chromium",
      std::vector<std::string>{"--headless=new", "--no-sandbox", "--enable-unsafe-swiftshader",
                               "--use-angle=swiftshader", "--disable-features=WebRtcHideLocalIpsWithMdns",
                               "--no-first-run", "--user-data-dir=" + profile, "--window-size=700,600", url});
}

inline std::string page_report(const WebServer& server, const std::string& name) {
  return (std::filesystem::path(server.report_dir) / (name + ".jsonl")).string();
}

// The page's last summary line (the one its finish() wrote, with "done", if it finished).
inline nlohmann::json page_summary(const WebServer& server, const std::string& name) {
  nlohmann::json last;
  for (const auto& l : json_lines(page_report(server, name)))
    if (l.value("kind", "") == "summary") last = l;
  return last;
}

// Waits until the page reported it finished (its frames decoded); false after `limit`.
inline bool wait_for_page(const WebServer& server, const std::string& name, std::chrono::seconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (std::chrono::steady_clock::now() < end) {
    if (page_summary(server, name).value("done", false)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

// Whether the page reported it opened the data channel.
inline bool page_opened(const WebServer& server, const std::string& name) {
  for (const auto& l : json_lines(page_report(server, name)))
    if (l.value("kind", "") == "open") return true;
  return false;
}

}  // namespace mbasic::testing
