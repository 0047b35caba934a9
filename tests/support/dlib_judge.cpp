#include "dlib_judge.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <opencv2/imgproc.hpp>

#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::testing {
namespace {

constexpr int kMinCropPx = 80;       // a crop smaller than this is not searched (the detector's window is 80 px)
constexpr double kCropMargin = 0.5;  // the crop around the last face: half its size beyond each side

// dlib's shape_predictor, read from the same file, evaluated the same way, but its last step
// keeps the cascade's floating-point shape (dlib's operator() stores whole-pixel points).
struct SubpixelPredictor {
  dlib::matrix<float, 0, 1> initial_shape;
  std::vector<std::vector<dlib::impl::regression_tree>> forests;
  std::vector<std::vector<unsigned long>> anchor_idx;
  std::vector<std::vector<dlib::vector<float, 2>>> deltas;

  // The layout of dlib's serialize(shape_predictor) (version 1), member by member.
  void read(std::istream& in) {
    int version = 0;
    dlib::deserialize(version, in);
    if (version != 1) throw dlib::serialization_error("not a version 1 dlib::shape_predictor");
    dlib::deserialize(initial_shape, in);
    dlib::deserialize(forests, in);
    dlib::deserialize(anchor_idx, in);
    dlib::deserialize(deltas, in);
  }

  std::array<Vec2, 68> operator()(const dlib::array2d<unsigned char>& img, const dlib::rectangle& rect) const {
    dlib::matrix<float, 0, 1> shape = initial_shape;
    std::vector<float> pixels;
    for (std::size_t level = 0; level < forests.size(); ++level) {
      dlib::impl::extract_feature_pixel_values(img, rect, shape, initial_shape, anchor_idx[level], deltas[level],
                                               pixels);
      unsigned long leaf = 0;
      for (const auto& tree : forests[level]) shape += tree(pixels, leaf);
    }
    const dlib::point_transform_affine to_image = dlib::impl::unnormalizing_tform(rect);
    std::array<Vec2, 68> out{};
    for (std::size_t i = 0; i < out.size(); ++i) {
      const dlib::vector<double, 2> p = to_image(dlib::vector<double, 2>(dlib::impl::location(shape, i)));
      out[i] = Vec2(p.x(), p.y());
    }
    return out;
  }
};

void to_dlib(const cv::Mat& grey, dlib::array2d<unsigned char>& out) {
  out.set_size(grey.rows, grey.cols);
  for (int y = 0; y < grey.rows; ++y) std::copy_n(grey.ptr<unsigned char>(y), grey.cols, &out[y][0]);
}

cv::Point2d centre(const dlib::rectangle& r) { return {(r.left() + r.right()) / 2.0, (r.top() + r.bottom()) / 2.0}; }

}  // namespace

struct DlibJudge::Impl {
  dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  SubpixelPredictor predictor;
  std::optional<dlib::rectangle> last;
  cv::Mat grey;
  dlib::array2d<unsigned char> image;
};

DlibJudge::DlibJudge(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
DlibJudge::DlibJudge(DlibJudge&&) noexcept = default;
DlibJudge& DlibJudge::operator=(DlibJudge&&) noexcept = default;
DlibJudge::~DlibJudge() = default;

Result<DlibJudge> DlibJudge::create(const std::string& model_path) {
  const std::string path = model_path.empty() ? encoder::kDefaultDlibModel : model_path;
  std::ifstream in(path, std::ios::binary);
  if (!in) return make_error(ErrorCode::not_found, "judge: dlib's model " + path + " not found (package libdlib-data)");
  auto impl = std::make_unique<Impl>();
  try {
    impl->predictor.read(in);
  } catch (const std::exception& e) {
    return make_error(ErrorCode::invalid_argument, "judge: " + path + " is not dlib's shape predictor: " + e.what());
  }
  if (impl->predictor.initial_shape.size() != 2 * 68 || impl->predictor.forests.empty() ||
      impl->predictor.anchor_idx.size() != impl->predictor.forests.size() ||
      impl->predictor.deltas.size() != impl->predictor.forests.size())
    return make_error(ErrorCode::invalid_argument, "judge: " + path + " is not a 68-point shape predictor");
  return DlibJudge(std::move(impl));
}

void DlibJudge::reset() { impl_->last.reset(); }

Result<std::optional<JudgedFace>> DlibJudge::judge(const cv::Mat& bgr) {
  if (bgr.empty() || bgr.type() != CV_8UC3) return make_error(ErrorCode::invalid_argument, "judge: not a BGR frame");
  Impl& m = *impl_;
  cv::cvtColor(bgr, m.grey, cv::COLOR_BGR2GRAY);
  std::optional<dlib::rectangle> face;
  if (m.last) {
    const long w = m.last->width(), h = m.last->height();
    const cv::Rect around =
        cv::Rect(static_cast<int>(m.last->left() - kCropMargin * w), static_cast<int>(m.last->top() - kCropMargin * h),
                 static_cast<int>(w * (1 + 2 * kCropMargin)), static_cast<int>(h * (1 + 2 * kCropMargin))) &
        cv::Rect(0, 0, bgr.cols, bgr.rows);
    if (around.width >= kMinCropPx && around.height >= kMinCropPx) {
      dlib::array2d<unsigned char> crop;
      to_dlib(m.grey(around), crop);
      const auto found = m.detector(crop);
      if (!found.empty()) {
        const cv::Point2d c = centre(*m.last) - cv::Point2d(around.x, around.y);
        const auto f = *std::min_element(found.begin(), found.end(), [&](const auto& a, const auto& b) {
          return cv::norm(centre(a) - c) < cv::norm(centre(b) - c);
        });
        face = dlib::rectangle(f.left() + around.x, f.top() + around.y, f.right() + around.x, f.bottom() + around.y);
      }
    }
  }
  to_dlib(m.grey, m.image);
  if (!face) {
    const auto found = m.detector(m.image);
    if (found.empty()) {
      m.last.reset();
      return std::optional<JudgedFace>();
    }
    const cv::Point2d c(bgr.cols / 2.0, bgr.rows / 2.0);
    face = *std::min_element(found.begin(), found.end(), [&](const auto& a, const auto& b) {
      return cv::norm(centre(a) - c) < cv::norm(centre(b) - c);
    });
  }
  m.last = face;
  JudgedFace out;
  out.landmarks = m.predictor(m.image, *face);
  out.points = encoder::points_from_ibug68(out.landmarks);
  return std::optional<JudgedFace>(out);
}

}  // namespace mbasic::testing
