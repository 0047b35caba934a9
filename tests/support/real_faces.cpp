#include "real_faces.hpp"

#include <filesystem>

#include <glm/geometric.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace mbasic::test {

Result<std::vector<RealFace>> real_faces_in(encoder::DlibExtractor& dlib, const std::string& file) {
  const cv::Mat img = cv::imread(file, cv::IMREAD_COLOR);
  if (img.empty()) return make_error(ErrorCode::io_error, "cannot read " + file);
  auto faces = dlib.detect_all(img);
  if (!faces) return faces.error();
  std::vector<RealFace> out;
  const double half = 0.5 * kRealCropSize;
  for (const auto& f : *faces) {
    // The face's centre (between the eyes' outer corners and the nose tip) to the crop's
    // centre; the face box 1/2.5 of the crop. Borders replicated where the crop leaves the
    // photograph.
    const double side = 2.5 * f.box.width;
    const Vec2 c = 0.5 * (f.landmarks[36] + f.landmarks[45]) * 0.5 + 0.5 * f.landmarks[33];
    const double scale = kRealCropSize / side;
    const cv::Mat m = (cv::Mat_<double>(2, 3) << scale, 0, half - scale * c.x, 0, scale, half - scale * c.y);
    RealFace rf;
    rf.image = std::filesystem::path(file).filename().string();
    rf.centre_x_fraction = c.x / img.cols;
    cv::warpAffine(img, rf.crop, m, cv::Size(kRealCropSize, kRealCropSize), cv::INTER_CUBIC, cv::BORDER_REPLICATE);
    std::array<Vec2, 68> lm;
    for (std::size_t k = 0; k < 68; ++k)
      lm[k] = Vec2(scale * f.landmarks[k].x + (half - scale * c.x), scale * f.landmarks[k].y + (half - scale * c.y));
    rf.reference = encoder::points_from_ibug68(lm);
    out.push_back(std::move(rf));
  }
  return out;
}

double normalised_mean_error(const FeaturePointSet& points, const FeaturePointSet& reference) {
  const double iod = glm::length(reference.at(FeaturePointId::eye_r_outer) - reference.at(FeaturePointId::eye_l_outer));
  double sum = 0;
  for (std::size_t k = 0; k < kCorePointCount; ++k) {
    const auto id = static_cast<FeaturePointId>(k);
    sum += glm::length(points.at(id) - reference.at(id));
  }
  return sum / kCorePointCount / iod;
}

}  // namespace mbasic::test
