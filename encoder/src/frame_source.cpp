#include "mbasic/encoder/frame_source.hpp"

#include <fnmatch.h>
#include <algorithm>
#include <filesystem>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "mbasic/encoder/v4l2_source.hpp"

namespace mbasic::encoder {
namespace {

namespace fs = std::filesystem;

class SyntheticSource final : public FrameSource {
 public:
  explicit SyntheticSource(std::unique_ptr<SyntheticCamera> cam, double fps) : cam_(std::move(cam)), fps_(fps) {}
  Result<CapturedFrame> next() override {
    auto f = cam_->next();
    if (!f) return f.error();
    CapturedFrame out;
    out.bgr = std::move(f->bgr);
    out.index = f->index;
    out.timestamp_us = static_cast<std::int64_t>(std::llround(f->time_s * 1e6));
    out.truth = std::move(f->truth);
    return out;
  }
  std::string description() const override { return "synthetic camera"; }
  std::optional<PinholeCamera> camera() const override { return cam_->camera(); }
  double fps() const override { return fps_; }

 private:
  std::unique_ptr<SyntheticCamera> cam_;
  double fps_;
};

bool is_image_file(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  for (const char* e : {".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm", ".tif", ".tiff", ".webp"})
    if (ext == e) return true;
  return false;
}

class ImageSource final : public FrameSource {
 public:
  explicit ImageSource(std::vector<std::string> files) : files_(std::move(files)) {}
  Result<CapturedFrame> next() override {
    if (at_ >= files_.size()) return make_error(ErrorCode::end_of_stream, "no more images");
    const std::string& path = files_[at_];
    CapturedFrame out;
    out.index = at_++;
    out.name = fs::path(path).filename().string();
    out.timestamp_us = static_cast<std::int64_t>(out.index) * 33333;
    // IMREAD_COLOR: grey files become 3-channel; a file that does not decode is an error
    // for this frame only.
    out.bgr = cv::imread(path, cv::IMREAD_COLOR);
    if (out.bgr.empty()) return make_error(ErrorCode::io_error, "image " + path + ": cannot be read or decoded");
    return out;
  }
  std::string description() const override { return std::to_string(files_.size()) + " images"; }

 private:
  std::vector<std::string> files_;
  std::size_t at_ = 0;
};

class VideoSource final : public FrameSource {
 public:
  static Result<std::unique_ptr<FrameSource>> open(const std::string& what, bool gstreamer) {
    auto s = std::unique_ptr<VideoSource>(new VideoSource(what));
    if (!gstreamer) {
      std::error_code ec;
      if (!fs::is_regular_file(what, ec)) return make_error(ErrorCode::not_found, "video file " + what + " not found");
    }
    s->cap_.open(what, gstreamer ? cv::CAP_GSTREAMER : cv::CAP_FFMPEG);
    if (!s->cap_.isOpened())
      return make_error(gstreamer ? ErrorCode::unavailable : ErrorCode::io_error,
                        (gstreamer ? "GStreamer pipeline \"" : "video file ") + what +
                            (gstreamer ? "\" does not start" : ": cannot be opened"));
    s->fps_ = s->cap_.get(cv::CAP_PROP_FPS);
    return std::unique_ptr<FrameSource>(std::move(s));
  }
  Result<CapturedFrame> next() override {
    CapturedFrame out;
    if (!cap_.read(out.bgr) || out.bgr.empty())
      return make_error(ErrorCode::end_of_stream, "video " + what_ + " ended");
    out.index = index_++;
    const double ms = cap_.get(cv::CAP_PROP_POS_MSEC);
    out.timestamp_us = ms > 0 ? static_cast<std::int64_t>(ms * 1000)
                              : static_cast<std::int64_t>(out.index * 1e6 / (fps_ > 0 ? fps_ : 30));
    if (out.bgr.channels() == 1) cv::cvtColor(out.bgr, out.bgr, cv::COLOR_GRAY2BGR);
    return out;
  }
  std::string description() const override { return "video " + what_; }
  double fps() const override { return fps_; }

 private:
  explicit VideoSource(std::string what) : what_(std::move(what)) {}
  std::string what_;
  cv::VideoCapture cap_;
  double fps_ = 0;
  std::uint64_t index_ = 0;
};

}  // namespace

Result<std::vector<std::string>> expand_image_spec(const std::string& spec) {
  if (spec.empty()) return make_error(ErrorCode::invalid_argument, "images: needs a directory or a glob");
  std::vector<std::string> files;
  std::error_code ec;
  const fs::path p(spec);
  if (fs::is_directory(p, ec)) {
    for (const auto& e : fs::directory_iterator(p, ec))
      if (e.is_regular_file(ec) && is_image_file(e.path())) files.push_back(e.path().string());
  } else if (spec.find_first_of("*?[") != std::string::npos) {
    const fs::path dir = p.has_parent_path() ? p.parent_path() : fs::path(".");
    if (dir.string().find_first_of("*?[") != std::string::npos)
      return make_error(ErrorCode::invalid_argument,
                        "images: a glob may only have wildcards in the file name: " + spec);
    const std::string pattern = p.filename().string();
    for (const auto& e : fs::directory_iterator(dir, ec))
      if (e.is_regular_file(ec) && fnmatch(pattern.c_str(), e.path().filename().c_str(), 0) == 0)
        files.push_back(e.path().string());
  } else if (fs::is_regular_file(p, ec)) {
    files.push_back(spec);
  } else {
    return make_error(ErrorCode::not_found,
                      "images: " + spec + " is neither a directory, a file nor a glob that matches");
  }
  if (files.empty()) return make_error(ErrorCode::not_found, "images: nothing matches " + spec);
  std::sort(files.begin(), files.end());
  return files;
}

Result<std::unique_ptr<FrameSource>> open_source(const std::string& spec, const SourceOptions& o) {
  const auto colon = spec.find(':');
  const std::string kind = spec.substr(0, colon);
  const std::string arg = colon == std::string::npos ? "" : spec.substr(colon + 1);
  if (kind == "synthetic") {
    SyntheticCameraOptions so;
    so.width = o.width;
    so.height = o.height;
    so.fps = o.fps;
    so.script = arg.empty() ? "talk" : arg;
    so.seed = o.seed;
    so.cluttered_background = o.cluttered;
    so.head = o.synthetic_head;
    so.noise_sigma = o.noise;
    so.exposure_variation = o.exposure_variation;
    auto cam = SyntheticCamera::create(so);
    if (!cam) return cam.error();
    return std::unique_ptr<FrameSource>(std::make_unique<SyntheticSource>(std::move(*cam), o.fps));
  }
  if (kind == "images") {
    auto files = expand_image_spec(arg);
    if (!files) return files.error();
    return std::unique_ptr<FrameSource>(std::make_unique<ImageSource>(std::move(*files)));
  }
  if (kind == "file") return VideoSource::open(arg, false);
  if (kind == "gst") return VideoSource::open(arg, true);
  if (kind == "v4l2") {
    V4l2Options vo;
    vo.device = arg.empty() ? "/dev/video0" : arg;
    vo.width = o.width;
    vo.height = o.height;
    vo.fps = o.fps;
    auto fmt = parse_pixel_format(o.pixel_format);
    if (!fmt) return fmt.error();
    vo.pixel_format = *fmt;
    auto cam = V4l2Source::open(vo);
    if (!cam) return cam.error();
    return std::unique_ptr<FrameSource>(std::move(*cam));
  }
  return make_error(ErrorCode::parse_error,
                    "source \"" + spec +
                        "\": the kinds are synthetic[:SCRIPT], images:DIR|GLOB, file:PATH, gst:PIPELINE, v4l2:DEVICE");
}

}  // namespace mbasic::encoder
