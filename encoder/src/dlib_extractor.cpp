// The second backend: dlib's HOG face detector and its 68-point shape predictor (the model
// Debian's libdlib-data ships), mapped onto the 22 points. Slower than the paper's extractor
// but indifferent to skin colour and lighting.
#include <algorithm>
#include <cmath>
#include <filesystem>

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <opencv2/imgproc.hpp>

#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::encoder {

struct DlibExtractor::Impl {
  DlibSettings settings;
  dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  dlib::shape_predictor predictor;
  std::optional<dlib::rectangle> last_box;
  std::optional<cv::Rect> hint;  // expect_face_near: where the next detection looks first
  int frames_since_detection = 0;
  dlib::array2d<unsigned char> grey;
  cv::Mat grey_cv;  // the same frame, for crops
};

namespace {

void to_dlib(const cv::Mat& grey, dlib::array2d<unsigned char>& out) {
  out.set_size(grey.rows, grey.cols);
  for (int y = 0; y < grey.rows; ++y) std::copy_n(grey.ptr<unsigned char>(y), grey.cols, &out[y][0]);
}

void to_grey(const cv::Mat& bgr, cv::Mat& grey_cv, dlib::array2d<unsigned char>& out) {
  cv::cvtColor(bgr, grey_cv, cv::COLOR_BGR2GRAY);
  to_dlib(grey_cv, out);
}

// The HOG detector's boxes, the image upsampled `upsample` times first (smaller faces).
std::vector<dlib::rectangle> detect_boxes(dlib::frontal_face_detector& detector,
                                          const dlib::array2d<unsigned char>& grey, int upsample) {
  if (upsample <= 0) return detector(grey);
  dlib::array2d<unsigned char> up;
  const double f = std::pow(2.0, upsample);
  up.set_size(static_cast<long>(grey.nr() * f), static_cast<long>(grey.nc() * f));
  dlib::resize_image(grey, up);
  std::vector<dlib::rectangle> boxes = detector(up);
  for (auto& b : boxes)
    b = dlib::rectangle(static_cast<long>(b.left() / f), static_cast<long>(b.top() / f),
                        static_cast<long>(b.right() / f), static_cast<long>(b.bottom() / f));
  return boxes;
}

std::array<Vec2, 68> landmarks_of(const dlib::full_object_detection& d) {
  std::array<Vec2, 68> out{};
  for (unsigned i = 0; i < 68 && i < d.num_parts(); ++i) out[i] = Vec2(d.part(i).x(), d.part(i).y());
  return out;
}

cv::Rect to_cv(const dlib::rectangle& r) {
  return cv::Rect(static_cast<int>(r.left()), static_cast<int>(r.top()), static_cast<int>(r.width()),
                  static_cast<int>(r.height()));
}

// The face nearest `last` among the detector's boxes in a crop around it (half its size
// beyond each side), in frame coordinates; none when the detector finds none there.
std::optional<dlib::rectangle> face_near(dlib::frontal_face_detector& detector, const cv::Mat& grey,
                                         const cv::Rect& last, int upsample) {
  const cv::Rect around = cv::Rect(last.x - last.width / 2, last.y - last.height / 2, 2 * last.width, 2 * last.height) &
                          cv::Rect(0, 0, grey.cols, grey.rows);
  if (around.width < 40 || around.height < 40) return std::nullopt;
  dlib::array2d<unsigned char> crop;
  to_dlib(grey(around), crop);
  const std::vector<dlib::rectangle> found = detect_boxes(detector, crop, upsample);
  if (found.empty()) return std::nullopt;
  const dlib::point c(last.x + last.width / 2 - around.x, last.y + last.height / 2 - around.y);
  const auto f = *std::min_element(found.begin(), found.end(), [&](const dlib::rectangle& x, const dlib::rectangle& y) {
    return dlib::length_squared(dlib::center(x) - c) < dlib::length_squared(dlib::center(y) - c);
  });
  return dlib::rectangle(f.left() + around.x, f.top() + around.y, f.right() + around.x, f.bottom() + around.y);
}

}  // namespace

DlibExtractor::DlibExtractor(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DlibExtractor::~DlibExtractor() = default;
void DlibExtractor::reset() {
  impl_->last_box.reset();
  impl_->hint.reset();
  impl_->frames_since_detection = 0;
}
void DlibExtractor::expect_face_near(const cv::Rect& box) { impl_->hint = box; }

Result<std::unique_ptr<DlibExtractor>> DlibExtractor::create(DlibSettings settings) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(settings.model_path, ec))
    return make_error(ErrorCode::not_found,
                      "dlib model " + settings.model_path + " not found (Debian package libdlib-data)");
  if (settings.upsample < 0 || settings.upsample > 3)
    return make_error(ErrorCode::invalid_argument, "dlib upsample outside 0..3");
  auto impl = std::make_unique<Impl>();
  impl->settings = settings;
  try {
    dlib::deserialize(settings.model_path) >> impl->predictor;
  } catch (const std::exception& e) {
    return make_error(ErrorCode::parse_error, "dlib model " + settings.model_path + ": " + e.what());
  }
  if (impl->predictor.num_parts() != 68)
    return make_error(ErrorCode::unsupported, "dlib model " + settings.model_path + " is not a 68-point model");
  return std::unique_ptr<DlibExtractor>(new DlibExtractor(std::move(impl)));
}

Result<std::vector<DlibExtractor::Face>> DlibExtractor::detect_all(const cv::Mat& bgr) {
  if (auto ok = check_frame(bgr); !ok) return ok.error();
  to_grey(bgr, impl_->grey_cv, impl_->grey);
  const std::vector<dlib::rectangle> boxes = detect_boxes(impl_->detector, impl_->grey, impl_->settings.upsample);
  std::vector<Face> faces;
  for (const auto& b : boxes) faces.push_back({to_cv(b), landmarks_of(impl_->predictor(impl_->grey, b))});
  return faces;
}

Result<FaceAnalysis> DlibExtractor::analyze(const cv::Mat& bgr) {
  if (auto ok = check_frame(bgr); !ok) return ok.error();
  Impl& m = *impl_;
  bool track = m.settings.tracking && m.last_box &&
               (m.settings.redetect_interval <= 0 || m.frames_since_detection < m.settings.redetect_interval);
  dlib::rectangle box;
  FaceAnalysis a;
  to_grey(bgr, m.grey_cv, m.grey);  // once: every path below reads it
  if (track) {
    box = *m.last_box;
    // The shape predictor finds a face's shape in any box, face or not: every few frames the
    // detector looks in a crop around the box (half the box's size beyond each side), and a
    // face it does not find there is looked for in the whole frame.
    if (m.settings.verify_interval > 0 && (m.frames_since_detection + 1) % m.settings.verify_interval == 0) {
      const auto near = face_near(m.detector, m.grey_cv, to_cv(box), m.settings.upsample);
      if (near) box = *near;
      else track = false;
    }
  }
  // Another backend's hint: a crop around where the face was, before the whole frame.
  std::optional<dlib::rectangle> hinted;
  if (!track && m.hint) hinted = face_near(m.detector, m.grey_cv, *m.hint, m.settings.upsample);
  m.hint.reset();
  if (track) {
    a.tracked = true;
    ++m.frames_since_detection;
  } else if (hinted) {
    box = *hinted;
    m.frames_since_detection = 0;
  } else {
    // The detector's boxes only: the shape predictor runs once, below, on the one chosen.
    const std::vector<dlib::rectangle> boxes = detect_boxes(m.detector, m.grey, m.settings.upsample);
    if (boxes.empty()) {
      m.last_box.reset();
      return make_error(ErrorCode::no_face, "no face: the HOG detector found none");
    }
    // Several faces: the one nearest the image centre (the speaker, assumption (a)).
    const cv::Point2d c(bgr.cols / 2.0, bgr.rows / 2.0);
    const auto middle = [](const dlib::rectangle& r) {
      const cv::Rect b = to_cv(r);
      return cv::Point2d((b.tl() + b.br()) / 2);
    };
    box = *std::min_element(boxes.begin(), boxes.end(), [&](const dlib::rectangle& x, const dlib::rectangle& y) {
      return cv::norm(middle(x) - c) < cv::norm(middle(y) - c);
    });
    m.frames_since_detection = 0;
  }
  const auto shape = m.predictor(m.grey, box);
  const auto lm = landmarks_of(shape);
  a.points = points_from_ibug68(lm);
  // The next frame's box: the landmarks' extent, scaled like the detector's boxes.
  double x0 = 1e18, y0 = 1e18, x1 = -1e18, y1 = -1e18;
  for (const auto& p : lm)
    x0 = std::min(x0, p.x), y0 = std::min(y0, p.y), x1 = std::max(x1, p.x), y1 = std::max(y1, p.y);
  const double w = x1 - x0, h = y1 - y0;
  if (w < 8 || h < 8 || x1 < 0 || y1 < 0 || x0 >= bgr.cols || y0 >= bgr.rows) {
    m.last_box.reset();
    return make_error(ErrorCode::no_face, "no face: the tracked face left the image");
  }
  m.last_box = dlib::rectangle(static_cast<long>(x0 - 0.02 * w), static_cast<long>(y0 - 0.12 * h),
                               static_cast<long>(x1 + 0.02 * w), static_cast<long>(y1 + 0.02 * h));
  a.face_box = to_cv(box);
  // (a), (b) and (e) from the box and the points; (c) and (d) cannot be told from a shape
  // predictor's answer, which places every point whether it saw it or not.
  auto& r = a.assumptions;
  r.checked = AssumptionReport::kA | AssumptionReport::kB | AssumptionReport::kE;
  r.face_centred = box.contains(dlib::point(bgr.cols / 2, bgr.rows / 2));
  r.face_large_enough = box.area() * 16.0 >= static_cast<double>(bgr.total());
  const Vec2 across = a.points.at(FeaturePointId::eye_l_outer) - a.points.at(FeaturePointId::eye_r_outer);
  r.axis_angle_deg = std::atan2(across.y, across.x) * 180.0 / kPi;  // the eye line's tilt is the face axis's roll
  r.axis_upright = std::abs(r.axis_angle_deg) < 90.0;
  r.face_area_fraction = box.area() / static_cast<double>(bgr.total());
  return a;
}

}  // namespace mbasic::encoder
