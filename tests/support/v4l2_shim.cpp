// An LD_PRELOAD library that makes one V4L2 capture device exist on a machine without a
// camera: open/ioctl/mmap/munmap/poll/close on its path are answered here, everything else
// goes to libc. It serves one image file (scaled to the negotiated size) as YUYV or MJPEG.
// Test-only; the encoder's V4L2 code is the real thing and does not know about it.
//
// Environment (read at every open, so one test process can change it between opens):
//   MBASIC_SHIM_DEVICE       the emulated path (default /dev/video0)
//   MBASIC_SHIM_IMAGE        the image to serve (default: a grey test pattern)
//   MBASIC_SHIM_FORMATS      "YUYV,MJPG" (default both)
//   MBASIC_SHIM_BUSY=1       open fails with EBUSY
//   MBASIC_SHIM_UNPLUG_AFTER N frames, then the device vanishes (POLLERR, ENODEV) ...
//   MBASIC_SHIM_REPLUG_MS    ... and opens fail with ENOENT for this long (default 1500)
#include <dlfcn.h>
#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/mman.h>
#include <unistd.h>
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdarg>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace {

using Clock = std::chrono::steady_clock;

struct Device {
  int fd = -1;
  std::uint32_t width = 640, height = 480, fourcc = V4L2_PIX_FMT_YUYV;
  std::vector<std::uint32_t> formats;
  struct Buffer {
    void* data = nullptr;
    std::size_t length = 0;
    bool queued = false;
    std::uint32_t used = 0;
  };
  std::vector<Buffer> buffers;
  bool streaming = false;
  long frames = 0, unplug_after = -1;
  bool unplugged = false;
  cv::Mat image;  // BGR, as loaded
};

// Recursive: OpenCV, called under the lock, may itself call mmap or munmap.
std::recursive_mutex g_mutex;
Device g_dev;
Clock::time_point g_absent_until{};

template <typename F>
F real(const char* name) {
  return reinterpret_cast<F>(dlsym(RTLD_NEXT, name));
}

std::string env(const char* name, const char* fallback) {
  const char* v = std::getenv(name);
  return v ? v : fallback;
}

bool is_device(const char* path) { return path && env("MBASIC_SHIM_DEVICE", "/dev/video0") == path; }

// The frame for the negotiated size and format, written into buffer b.
void fill(Device::Buffer& b) {
  cv::Mat bgr;
  if (!g_dev.image.empty())
    cv::resize(g_dev.image, bgr, cv::Size(static_cast<int>(g_dev.width), static_cast<int>(g_dev.height)));
  else bgr = cv::Mat(static_cast<int>(g_dev.height), static_cast<int>(g_dev.width), CV_8UC3, cv::Scalar(90, 120, 160));
  if (g_dev.fourcc == V4L2_PIX_FMT_YUYV) {
    // BT.601 studio range, as cameras send it; by hand, so no OpenCV worker threads start
    // inside an ioctl.
    auto* out = static_cast<std::uint8_t*>(b.data);
    auto clamp8 = [](double v) { return static_cast<std::uint8_t>(std::lround(std::min(255.0, std::max(0.0, v)))); };
    for (int y = 0; y < bgr.rows; ++y) {
      const auto* row = bgr.ptr<cv::Vec3b>(y);
      for (int x = 0; x + 1 < bgr.cols; x += 2) {
        double yy[2], u = 0, v = 0;
        for (int k = 0; k < 2; ++k) {
          const double B = row[x + k][0], G = row[x + k][1], R = row[x + k][2];
          yy[k] = 16 + 0.257 * R + 0.504 * G + 0.098 * B;
          u += 0.5 * (128 - 0.148 * R - 0.291 * G + 0.439 * B);
          v += 0.5 * (128 + 0.439 * R - 0.368 * G - 0.071 * B);
        }
        std::uint8_t* o = out + (static_cast<std::size_t>(y) * bgr.cols + x) * 2;
        o[0] = clamp8(yy[0]);
        o[1] = clamp8(u);
        o[2] = clamp8(yy[1]);
        o[3] = clamp8(v);
      }
    }
    b.used = g_dev.width * g_dev.height * 2;
  } else {
    std::vector<std::uint8_t> jpeg;
    cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 92});
    const std::size_t n = std::min(jpeg.size(), b.length);
    std::memcpy(b.data, jpeg.data(), n);
    b.used = static_cast<std::uint32_t>(n);
  }
}

int fail(int e) {
  errno = e;
  return -1;
}

bool supported(std::uint32_t f) {
  for (auto g : g_dev.formats)
    if (g == f) return true;
  return false;
}

// Long on purpose: one case per V4L2 ioctl the emulated device answers.
int device_ioctl(unsigned long req, void* arg) {
  if (g_dev.unplugged) return fail(ENODEV);
  switch (req) {
    case VIDIOC_QUERYCAP: {
      auto* c = static_cast<v4l2_capability*>(arg);
      std::memset(c, 0, sizeof *c);
      std::strcpy(reinterpret_cast<char*>(c->driver), "mbasic-shim");
      std::strcpy(reinterpret_cast<char*>(c->card), "mbasic emulated camera");
      c->capabilities = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING | V4L2_CAP_DEVICE_CAPS;
      c->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
      return 0;
    }
    case VIDIOC_ENUM_FMT: {
      auto* d = static_cast<v4l2_fmtdesc*>(arg);
      if (d->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || d->index >= g_dev.formats.size()) return fail(EINVAL);
      d->pixelformat = g_dev.formats[d->index];
      std::strcpy(reinterpret_cast<char*>(d->description),
                  d->pixelformat == V4L2_PIX_FMT_YUYV ? "YUYV 4:2:2" : "Motion-JPEG");
      return 0;
    }
    case VIDIOC_ENUM_FRAMESIZES: {
      auto* s = static_cast<v4l2_frmsizeenum*>(arg);
      static const std::uint32_t sizes[][2] = {{640, 480}, {320, 240}};
      if (!supported(s->pixel_format) || s->index >= 2) return fail(EINVAL);
      s->type = V4L2_FRMSIZE_TYPE_DISCRETE;
      s->discrete.width = sizes[s->index][0];
      s->discrete.height = sizes[s->index][1];
      return 0;
    }
    case VIDIOC_S_FMT: {
      auto* f = static_cast<v4l2_format*>(arg);
      if (g_dev.streaming || !g_dev.buffers.empty()) return fail(EBUSY);
      // Like real drivers: an unknown format or size is replaced by the nearest offered one.
      if (!supported(f->fmt.pix.pixelformat)) f->fmt.pix.pixelformat = g_dev.formats.front();
      if (f->fmt.pix.width <= 320) f->fmt.pix.width = 320, f->fmt.pix.height = 240;
      else f->fmt.pix.width = 640, f->fmt.pix.height = 480;
      f->fmt.pix.bytesperline = f->fmt.pix.pixelformat == V4L2_PIX_FMT_YUYV ? f->fmt.pix.width * 2 : 0;
      f->fmt.pix.sizeimage = f->fmt.pix.width * f->fmt.pix.height * 2;
      g_dev.width = f->fmt.pix.width;
      g_dev.height = f->fmt.pix.height;
      g_dev.fourcc = f->fmt.pix.pixelformat;
      return 0;
    }
    case VIDIOC_S_PARM: {
      auto* p = static_cast<v4l2_streamparm*>(arg);
      p->parm.capture.timeperframe.numerator = 1;
      p->parm.capture.timeperframe.denominator = 30;
      return 0;
    }
    case VIDIOC_REQBUFS: {
      auto* r = static_cast<v4l2_requestbuffers*>(arg);
      if (r->memory != V4L2_MEMORY_MMAP) return fail(EINVAL);
      if (g_dev.streaming) return fail(EBUSY);
      for (auto& b : g_dev.buffers) real<int (*)(void*, size_t)>("munmap")(b.data, b.length);
      g_dev.buffers.clear();
      r->count = std::min<std::uint32_t>(r->count, 8);
      for (std::uint32_t i = 0; i < r->count; ++i) {
        Device::Buffer b;
        b.length = g_dev.width * g_dev.height * 2;
        // libc's mmap, not this file's (which would take the lock again).
        b.data = real<void* (*)(void*, size_t, int, int, int, off_t)>("mmap")(nullptr, b.length, PROT_READ | PROT_WRITE,
                                                                              MAP_SHARED | MAP_ANONYMOUS, -1, 0);
        g_dev.buffers.push_back(b);
      }
      return 0;
    }
    case VIDIOC_QUERYBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->index >= g_dev.buffers.size()) return fail(EINVAL);
      b->length = static_cast<std::uint32_t>(g_dev.buffers[b->index].length);
      b->m.offset = b->index * 0x100000u;  // a cookie for mmap
      return 0;
    }
    case VIDIOC_QBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->index >= g_dev.buffers.size()) return fail(EINVAL);
      g_dev.buffers[b->index].queued = true;
      return 0;
    }
    case VIDIOC_DQBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (!g_dev.streaming) return fail(EINVAL);
      for (std::uint32_t i = 0; i < g_dev.buffers.size(); ++i) {
        auto& buf = g_dev.buffers[i];
        if (!buf.queued) continue;
        buf.queued = false;
        fill(buf);
        b->index = i;
        b->bytesused = buf.used;
        b->flags = 0;
        b->sequence = static_cast<std::uint32_t>(g_dev.frames);
        timespec ts{};
        clock_gettime(CLOCK_MONOTONIC, &ts);
        b->timestamp.tv_sec = ts.tv_sec;
        b->timestamp.tv_usec = ts.tv_nsec / 1000;
        ++g_dev.frames;
        return 0;
      }
      return fail(EAGAIN);
    }
    case VIDIOC_STREAMON:
      g_dev.streaming = true;
      return 0;
    case VIDIOC_STREAMOFF:
      g_dev.streaming = false;
      return 0;
    default:
      return fail(ENOTTY);
  }
}

}  // namespace

extern "C" {

// open's optional third argument, present only when the flags create a file.
#define MBASIC_SHIM_MODE_ARG(flags, mode) \
  mode_t mode = 0;                        \
  if ((flags) & (O_CREAT | O_TMPFILE)) {  \
    va_list ap;                           \
    va_start(ap, flags);                  \
    mode = va_arg(ap, mode_t);            \
    va_end(ap);                           \
  }

int open(const char* path, int flags, ...) {
  MBASIC_SHIM_MODE_ARG(flags, mode)
  if (!is_device(path)) return real<int (*)(const char*, int, ...)>("open")(path, flags, mode);
  std::lock_guard<std::recursive_mutex> lock(g_mutex);
  if (Clock::now() < g_absent_until) return fail(ENOENT);
  if (env("MBASIC_SHIM_BUSY", "0") == "1" || g_dev.fd >= 0) return fail(EBUSY);
  g_dev = Device{};
  g_dev.fd = real<int (*)(const char*, int, ...)>("open")("/dev/null", O_RDWR | O_CLOEXEC, 0);
  const std::string formats = env("MBASIC_SHIM_FORMATS", "YUYV,MJPG");
  if (formats.find("YUYV") != std::string::npos) g_dev.formats.push_back(V4L2_PIX_FMT_YUYV);
  if (formats.find("MJPG") != std::string::npos) g_dev.formats.push_back(V4L2_PIX_FMT_MJPEG);
  if (g_dev.formats.empty()) g_dev.formats.push_back(V4L2_PIX_FMT_YUYV);
  g_dev.unplug_after = std::atol(env("MBASIC_SHIM_UNPLUG_AFTER", "-1").c_str());
  const std::string image = env("MBASIC_SHIM_IMAGE", "");
  if (!image.empty()) g_dev.image = cv::imread(image, cv::IMREAD_COLOR);
  return g_dev.fd;
}

int open64(const char* path, int flags, ...) {
  MBASIC_SHIM_MODE_ARG(flags, mode)
  if (!is_device(path)) return real<int (*)(const char*, int, ...)>("open64")(path, flags, mode);
  return open(path, flags);
}

int close(int fd) {
  {
    std::lock_guard<std::recursive_mutex> lock(g_mutex);
    if (fd >= 0 && fd == g_dev.fd) {
      for (auto& b : g_dev.buffers) real<int (*)(void*, size_t)>("munmap")(b.data, b.length);
      g_dev.buffers.clear();
      g_dev.fd = -1;
    }
  }
  return real<int (*)(int)>("close")(fd);
}

int ioctl(int fd, unsigned long req, ...) {
  va_list ap;
  va_start(ap, req);
  void* arg = va_arg(ap, void*);
  va_end(ap);
  {
    std::lock_guard<std::recursive_mutex> lock(g_mutex);
    if (fd >= 0 && fd == g_dev.fd) return device_ioctl(req, arg);
  }
  return real<int (*)(int, unsigned long, void*)>("ioctl")(fd, req, arg);
}

void* mmap(void* addr, size_t len, int prot, int flags, int fd, off_t off) {
  {
    std::lock_guard<std::recursive_mutex> lock(g_mutex);
    if (fd >= 0 && fd == g_dev.fd) {
      const auto i = static_cast<std::size_t>(off / 0x100000);
      if (i >= g_dev.buffers.size() || len > g_dev.buffers[i].length) {
        errno = EINVAL;
        return MAP_FAILED;
      }
      return g_dev.buffers[i].data;  // the shim owns the mapping; munmap of it is a no-op
    }
  }
  return real<void* (*)(void*, size_t, int, int, int, off_t)>("mmap")(addr, len, prot, flags, fd, off);
}

void* mmap64(void* addr, size_t len, int prot, int flags, int fd, off_t off) {
  return mmap(addr, len, prot, flags, fd, off);
}

int munmap(void* addr, size_t len) {
  {
    std::lock_guard<std::recursive_mutex> lock(g_mutex);
    for (const auto& b : g_dev.buffers)
      if (b.data == addr) return 0;
  }
  return real<int (*)(void*, size_t)>("munmap")(addr, len);
}

int poll(pollfd* fds, nfds_t n, int timeout) {
  {
    std::lock_guard<std::recursive_mutex> lock(g_mutex);
    if (n == 1 && fds[0].fd >= 0 && fds[0].fd == g_dev.fd) {
      if (g_dev.unplug_after >= 0 && g_dev.frames >= g_dev.unplug_after && !g_dev.unplugged) {
        g_dev.unplugged = true;
        g_absent_until =
            Clock::now() + std::chrono::milliseconds(std::atol(env("MBASIC_SHIM_REPLUG_MS", "1500").c_str()));
      }
      fds[0].revents = g_dev.unplugged ? (POLLERR | POLLHUP) : (g_dev.streaming ? POLLIN : 0);
      return fds[0].revents ? 1 : 0;
    }
  }
  return real<int (*)(pollfd*, nfds_t, int)>("poll")(fds, n, timeout);
}

}  // extern "C"
