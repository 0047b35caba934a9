#include "mbasic/encoder/v4l2_source.hpp"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>
#include <cerrno>
#include <cstring>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace mbasic::encoder {
namespace {

int xioctl(int fd, unsigned long request, void* arg) {
  int r;
  do r = ::ioctl(fd, request, arg);
  while (r == -1 && errno == EINTR);
  return r;
}

std::string fourcc_name(std::uint32_t f) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) s[static_cast<std::size_t>(i)] = static_cast<char>((f >> (8 * i)) & 0xff);
  return s;
}

Error sys_error(ErrorCode code, const std::string& device, const std::string& what) {
  return make_error(code, "camera " + device + ": " + what + ": " + std::strerror(errno));
}

Result<int> open_device(const std::string& device) {
  const int fd = ::open(device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd >= 0) return fd;
  if (errno == ENOENT || errno == ENXIO || errno == ENODEV)
    return sys_error(ErrorCode::not_found, device, "no such device");
  if (errno == EBUSY) return sys_error(ErrorCode::unavailable, device, "busy (another program has it)");
  return sys_error(ErrorCode::unavailable, device, "cannot open");
}

}  // namespace

Result<PixelFormat> parse_pixel_format(std::string_view name) {
  std::string n(name);
  for (auto& c : n) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  if (n == "YUYV") return PixelFormat::yuyv;
  if (n == "MJPG" || n == "MJPEG") return PixelFormat::mjpeg;
  return make_error(ErrorCode::invalid_argument, "pixel format \"" + std::string(name) + "\": YUYV or MJPG");
}

namespace {

std::vector<V4l2Format> enumerate_formats(int fd) {
  std::vector<V4l2Format> out;
  for (std::uint32_t i = 0;; ++i) {
    v4l2_fmtdesc d{};
    d.index = i;
    d.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (xioctl(fd, VIDIOC_ENUM_FMT, &d) != 0) break;
    V4l2Format f;
    f.fourcc = fourcc_name(d.pixelformat);
    f.description = reinterpret_cast<const char*>(d.description);
    for (std::uint32_t k = 0;; ++k) {
      v4l2_frmsizeenum s{};
      s.index = k;
      s.pixel_format = d.pixelformat;
      if (xioctl(fd, VIDIOC_ENUM_FRAMESIZES, &s) != 0 || s.type != V4L2_FRMSIZE_TYPE_DISCRETE) break;
      f.sizes.emplace_back(static_cast<int>(s.discrete.width), static_cast<int>(s.discrete.height));
    }
    out.push_back(std::move(f));
  }
  return out;
}

}  // namespace

Result<std::vector<V4l2Format>> V4l2Source::list_formats(const std::string& device) {
  auto fd = open_device(device);
  if (!fd) return fd.error();
  auto out = enumerate_formats(*fd);
  ::close(*fd);
  return out;
}

Result<std::unique_ptr<V4l2Source>> V4l2Source::open(const V4l2Options& o) {
  if (o.width < 16 || o.height < 16 || o.width > 8192 || o.height > 8192)
    return make_error(ErrorCode::invalid_argument, "camera size outside 16..8192");
  if (!(o.fps > 0 && o.fps <= 1000))
    return make_error(ErrorCode::invalid_argument, "camera frame rate outside (0, 1000]");
  if (o.buffers < 2 || o.buffers > 32) return make_error(ErrorCode::invalid_argument, "camera buffers outside 2..32");
  auto s = std::unique_ptr<V4l2Source>(new V4l2Source(o));
  if (auto ok = s->start(); !ok) return ok.error();
  return s;
}

Result<void> V4l2Source::start() {
  const std::string& dev = options_.device;
  auto fd = open_device(dev);
  if (!fd) return fd.error();
  fd_ = *fd;
  auto fail = [&](Error e) -> Result<void> {
    stop();
    return e;
  };
  v4l2_capability cap{};
  if (xioctl(fd_, VIDIOC_QUERYCAP, &cap) != 0) return fail(sys_error(ErrorCode::unsupported, dev, "not a V4L2 device"));
  const std::uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
  if (!(caps & V4L2_CAP_VIDEO_CAPTURE))
    return fail(make_error(ErrorCode::unsupported, "camera " + dev + ": not a video capture device"));
  if (!(caps & V4L2_CAP_STREAMING))
    return fail(make_error(ErrorCode::unsupported, "camera " + dev + ": does not support streaming I/O"));

  const std::uint32_t want = options_.pixel_format == PixelFormat::yuyv ? V4L2_PIX_FMT_YUYV : V4L2_PIX_FMT_MJPEG;
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.width = static_cast<std::uint32_t>(options_.width);
  fmt.fmt.pix.height = static_cast<std::uint32_t>(options_.height);
  fmt.fmt.pix.pixelformat = want;
  fmt.fmt.pix.field = V4L2_FIELD_ANY;
  if (xioctl(fd_, VIDIOC_S_FMT, &fmt) != 0)
    return fail(
        sys_error(errno == EBUSY ? ErrorCode::unavailable : ErrorCode::unsupported, dev, "cannot set the format"));
  if (fmt.fmt.pix.pixelformat != want) {
    std::string offered;
    for (const auto& f : enumerate_formats(fd_)) offered += (offered.empty() ? "" : ", ") + f.fourcc;
    return fail(make_error(ErrorCode::unsupported, "camera " + dev + ": does not offer " + fourcc_name(want) +
                                                       " (it offers: " + offered + ")"));
  }
  width_ = static_cast<int>(fmt.fmt.pix.width);
  height_ = static_cast<int>(fmt.fmt.pix.height);
  fourcc_ = fmt.fmt.pix.pixelformat;
  if (width_ <= 0 || height_ <= 0)
    return fail(make_error(ErrorCode::unsupported, "camera " + dev + ": driver gave an empty size"));
  if (fourcc_ == V4L2_PIX_FMT_YUYV && fmt.fmt.pix.bytesperline < static_cast<std::uint32_t>(2 * width_))
    return fail(
        make_error(ErrorCode::unsupported, "camera " + dev + ": driver gave a YUYV line shorter than its width"));

  // The frame rate is a request: drivers round it; not every driver supports S_PARM.
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  parm.parm.capture.timeperframe.numerator = 1000;
  parm.parm.capture.timeperframe.denominator = static_cast<std::uint32_t>(std::lround(options_.fps * 1000));
  if (xioctl(fd_, VIDIOC_S_PARM, &parm) == 0 && parm.parm.capture.timeperframe.numerator > 0)
    options_.fps =
        parm.parm.capture.timeperframe.denominator / static_cast<double>(parm.parm.capture.timeperframe.numerator);

  v4l2_requestbuffers req{};
  req.count = static_cast<std::uint32_t>(options_.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (xioctl(fd_, VIDIOC_REQBUFS, &req) != 0)
    return fail(sys_error(errno == EBUSY ? ErrorCode::unavailable : ErrorCode::unsupported, dev,
                          errno == EBUSY ? "busy (another program streams from it)" : "no mmap streaming"));
  if (req.count < 2) return fail(make_error(ErrorCode::unavailable, "camera " + dev + ": too few buffers"));
  for (std::uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer b{};
    b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    b.memory = V4L2_MEMORY_MMAP;
    b.index = i;
    if (xioctl(fd_, VIDIOC_QUERYBUF, &b) != 0)
      return fail(sys_error(ErrorCode::unavailable, dev, "cannot query a buffer"));
    void* p = ::mmap(nullptr, b.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, b.m.offset);
    if (p == MAP_FAILED) return fail(sys_error(ErrorCode::unavailable, dev, "cannot map a buffer"));
    buffers_.push_back({p, b.length});
    if (xioctl(fd_, VIDIOC_QBUF, &b) != 0) return fail(sys_error(ErrorCode::unavailable, dev, "cannot queue a buffer"));
  }
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (xioctl(fd_, VIDIOC_STREAMON, &type) != 0)
    return fail(
        sys_error(errno == EBUSY ? ErrorCode::unavailable : ErrorCode::unavailable, dev, "cannot start streaming"));
  return {};
}

void V4l2Source::stop() noexcept {
  if (fd_ >= 0) {
    v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    xioctl(fd_, VIDIOC_STREAMOFF, &type);
  }
  for (auto& b : buffers_) ::munmap(b.data, b.length);
  buffers_.clear();
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

V4l2Source::~V4l2Source() { stop(); }

std::string V4l2Source::description() const {
  return "camera " + options_.device + " " + std::to_string(width_) + "x" + std::to_string(height_) + " " +
         fourcc_name(fourcc_);
}

Result<CapturedFrame> V4l2Source::next() {
  const std::string& dev = options_.device;
  if (fd_ < 0) {
    // Unplugged earlier: try again once a second, waiting here until then, so that a caller
    // looping over next() neither spins a core nor floods its log while the camera is gone.
    const auto next_try = last_reopen_attempt_ + kReopenInterval;
    if (std::chrono::steady_clock::now() < next_try) std::this_thread::sleep_until(next_try);
    last_reopen_attempt_ = std::chrono::steady_clock::now();
    if (auto ok = start(); !ok) return make_error(ErrorCode::unavailable, ok.error().message + " (will retry)");
    ++reopens_;
  }
  auto lost = [&](const std::string& what) -> Result<CapturedFrame> {
    Error e = sys_error(ErrorCode::unavailable, dev, what);
    stop();
    last_reopen_attempt_ = std::chrono::steady_clock::now();
    return e;
  };
  pollfd p{fd_, POLLIN, 0};
  int r;
  do r = ::poll(&p, 1, options_.timeout_ms);
  while (r == -1 && errno == EINTR);
  if (r == 0)
    return make_error(ErrorCode::unavailable,
                      "camera " + dev + ": no frame within " + std::to_string(options_.timeout_ms) + " ms");
  if (r < 0 || (p.revents & (POLLERR | POLLHUP | POLLNVAL))) {
    if (r > 0) errno = ENODEV;
    return lost("unplugged or failed");
  }
  v4l2_buffer b{};
  b.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  b.memory = V4L2_MEMORY_MMAP;
  if (xioctl(fd_, VIDIOC_DQBUF, &b) != 0) {
    if (errno == EAGAIN) return make_error(ErrorCode::unavailable, "camera " + dev + ": no frame ready");
    return lost("unplugged or failed");
  }
  CapturedFrame out;
  out.index = index_++;
  out.timestamp_us = static_cast<std::int64_t>(b.timestamp.tv_sec) * 1000000 + b.timestamp.tv_usec;
  Result<void> conv;
  if (b.index >= buffers_.size() || b.bytesused > buffers_[b.index].length) {
    conv = make_error(ErrorCode::io_error, "camera " + dev + ": driver returned a bad buffer");
  } else if (b.flags & V4L2_BUF_FLAG_ERROR) {
    conv = make_error(ErrorCode::io_error, "camera " + dev + ": the driver flagged a corrupt frame");
  } else if (fourcc_ == V4L2_PIX_FMT_YUYV) {
    if (b.bytesused < static_cast<std::uint32_t>(2 * width_ * height_)) {
      conv = make_error(ErrorCode::io_error, "camera " + dev + ": short YUYV frame");
    } else {
      const cv::Mat yuyv(height_, width_, CV_8UC2, buffers_[b.index].data);
      cv::cvtColor(yuyv, out.bgr, cv::COLOR_YUV2BGR_YUYV);
    }
  } else {
    const cv::Mat jpeg(1, static_cast<int>(b.bytesused), CV_8UC1, buffers_[b.index].data);
    out.bgr = cv::imdecode(jpeg, cv::IMREAD_COLOR);
    if (out.bgr.empty()) conv = make_error(ErrorCode::io_error, "camera " + dev + ": a MJPEG frame does not decode");
  }
  if (xioctl(fd_, VIDIOC_QBUF, &b) != 0) return lost("cannot requeue a buffer");
  if (!conv) return conv.error();
  return out;
}

}  // namespace mbasic::encoder
