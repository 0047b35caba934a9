#pragma once
// A V4L2 camera, driven directly: open, VIDIOC_QUERYCAP, S_FMT, S_PARM, REQBUFS + mmap
// streaming, poll, DQBUF/QBUF. YUYV and MJPEG are converted to BGR; frames carry the
// driver's buffer timestamps. A camera that goes away mid-stream is reported (unavailable)
// and reopened on later calls, at most once a second, until it is back.
// Plain open/ioctl/mmap/poll (not libv4l2) so tests can emulate a device with an LD_PRELOAD
// shim (tests/support/v4l2_shim.cpp).

#include <chrono>
#include <string>
#include <string_view>
#include <vector>

#include "mbasic/encoder/frame_source.hpp"

namespace mbasic::encoder {

enum class PixelFormat { yuyv, mjpeg };
// "YUYV" or "MJPG" (also "MJPEG"), case-insensitive.
Result<PixelFormat> parse_pixel_format(std::string_view name);

struct V4l2Options {
  std::string device = "/dev/video0";
  int width = 640, height = 480;
  double fps = 30;
  PixelFormat pixel_format = PixelFormat::yuyv;
  int buffers = 4;
  int timeout_ms = 2000;  // no frame within this: the camera is reported stalled
};

struct V4l2Format {
  std::string fourcc;                      // "YUYV", "MJPG", ...
  std::string description;                 // the driver's words
  std::vector<std::pair<int, int>> sizes;  // discrete sizes the driver lists (may be empty)
};

class V4l2Source final : public FrameSource {
 public:
  // not_found: no such device; unavailable: busy or cannot stream; unsupported: not a capture
  // device, or the format or size is not offered (the message lists what is).
  static Result<std::unique_ptr<V4l2Source>> open(const V4l2Options& options);
  static Result<std::vector<V4l2Format>> list_formats(const std::string& device);
  ~V4l2Source() override;
  V4l2Source(const V4l2Source&) = delete;
  V4l2Source& operator=(const V4l2Source&) = delete;

  Result<CapturedFrame> next() override;
  std::string description() const override;
  double fps() const override { return options_.fps; }
  bool live() const override { return true; }
  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }
  std::uint64_t reopen_count() const noexcept { return reopens_; }

 private:
  explicit V4l2Source(V4l2Options options) : options_(std::move(options)) {}
  Result<void> start();
  void stop() noexcept;

  struct Buffer {
    void* data = nullptr;
    std::size_t length = 0;
  };
  V4l2Options options_;
  int fd_ = -1;
  std::vector<Buffer> buffers_;
  int width_ = 0, height_ = 0;
  std::uint32_t fourcc_ = 0;
  std::uint64_t index_ = 0, reopens_ = 0;
  std::chrono::steady_clock::time_point last_reopen_attempt_{};
  // A camera that vanished is looked for again this often (next() waits in between).
  static constexpr auto kReopenInterval = std::chrono::seconds(1);
};

}  // namespace mbasic::encoder
