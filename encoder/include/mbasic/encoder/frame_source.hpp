#pragma once
// Frame sources behind one small interface: the synthetic camera (frames with ground truth),
// still images (a directory or a glob, sorted by name), video files and GStreamer pipelines
// (OpenCV), and V4L2 cameras (v4l2_source.hpp: open/ioctl/mmap/poll directly).
// A source spec is "KIND:ARG": synthetic[:SCRIPT], images:DIR|GLOB, file:PATH, gst:PIPELINE,
// v4l2:DEVICE (see docs/running.md).

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core/mat.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/result.hpp"
#include "mbasic/encoder/synthetic_camera.hpp"

namespace mbasic::encoder {

struct CapturedFrame {
  cv::Mat bgr;                       // CV_8UC3
  std::uint64_t index = 0;           // 0, 1, 2, ... per source
  std::int64_t timestamp_us = 0;     // capture time (driver timestamp, file position or script time)
  std::string name;                  // the image file name, when the source has names
  std::optional<GroundTruth> truth;  // the synthetic camera's truth
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next frame. Errors: end_of_stream when a finite source is done; io_error for a frame
  // that cannot be read (a corrupt image: the source goes on with the next one);
  // unavailable when a device stopped (unplugged).
  virtual Result<CapturedFrame> next() = 0;
  virtual std::string description() const = 0;
  // The camera's intrinsics when the source knows them (the synthetic camera does).
  virtual std::optional<PinholeCamera> camera() const { return std::nullopt; }
  // Nominal frame rate (0: unknown).
  virtual double fps() const { return 0; }
  // A camera: frames come in real time whether they are read or not, so a frame held back
  // goes stale (the encoder does not stream its calibration frames from such a source).
  virtual bool live() const { return false; }
};

struct SourceOptions {
  int width = 640, height = 480;  // requested size (v4l2, synthetic)
  double fps = 30;
  std::string pixel_format = "YUYV";  // v4l2: YUYV or MJPG
  std::uint32_t seed = 1;             // synthetic
  bool cluttered = false;             // synthetic
  std::string synthetic_head;         // synthetic: a built-in head (empty: the default)
  double noise = 0;                   // synthetic
  double exposure_variation = 0;      // synthetic
};

// Opens a source from its spec. parse_error for an unknown kind, not_found for a missing
// file or device, and the source's own errors.
Result<std::unique_ptr<FrameSource>> open_source(const std::string& spec, const SourceOptions& options);

// The files an images: spec names, sorted by name: a directory's image files, or a glob's
// matches (* and ? in the file name part). not_found when nothing matches.
Result<std::vector<std::string>> expand_image_spec(const std::string& spec);

}  // namespace mbasic::encoder
