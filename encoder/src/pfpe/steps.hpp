#pragma once
// The paper's feature point extractor (PFPE, section 3.1; ../shared/paper/NOTES.md), as its
// steps. This header is the map of encoder/src/pfpe/; each file does one job:
//   colour.cpp      the face's colour and the masks: face-coloured, dark, lip-red, objects
//   blobs.cpp       connected objects and the geometry of face coordinates, row profiles
//   brows_eyes.cpp  the brow and eye points of their objects; a brow found above an eye
//   nose_mouth.cpp  the nostrils and the mouth below the eyes, by facial proportions
//   points.cpp      the 22 points from the found objects, their checks and confidences
//   detect.cpp      a full detection: the face region, its axis, the special objects, the
//                   brow-and-eye search with its fallbacks (eyes first, the eye detector)
//   extractor.cpp   PfpeExtractor: tracking in windows around the last features, and the
//                   periodic re-detection beside it on a second thread
// Internal to the encoder library: the public interface is PfpeExtractor (analyzer.hpp).
#include <array>
#include <cstdint>
#include <future>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/objdetect.hpp>

#include "mbasic/encoder/analyzer.hpp"

namespace mbasic::encoder::pfpe {

using P = FeaturePointId;

// --- colour.cpp ------------------------------------------------------------------------

struct FaceColour {
  double y = 0, cr = 0, cb = 0;
};

// The masks one search needs, over a region of the frame.
struct Masks {
  cv::Rect rect;
  cv::Mat skin;  // face colour
  cv::Mat dark;  // luma below dark_fraction of the face's
};

// Special objects over a region: not face-coloured (skin mask opened, so speckle is not a
// hole), darker than dark_fraction of the face, or darker than its surroundings by
// dark_contrast (black-hat of the luma with a kernel of about a ninth of the face).
// The two parts of it: what does not depend on dark_contrast (not face-coloured, or dark)
// and the black-hat, so the detection's contrast rungs threshold one black-hat.
struct ObjectEvidence {
  cv::Mat not_skin_or_dark, blackhat;
  cv::Mat objects(double contrast, const FaceColour& c) const { return not_skin_or_dark | (blackhat > contrast * c.y); }
};

FaceColour median_colour(const cv::Mat& ycrcb, const cv::Rect& r);
bool plausible_skin(const FaceColour& c);
bool shaded_skin(const cv::Vec3b& v, const FaceColour& c, double tolerance);
cv::Mat skin_mask(const cv::Mat& ycrcb_roi, const FaceColour& c, int tolerance);
Masks compute_masks(const cv::Mat& ycrcb, const cv::Rect& rect, const FaceColour& c, const PfpeSettings& s);
cv::Mat lip_mask(const cv::Mat& ycrcb, const cv::Rect& rect, const FaceColour& c, const PfpeSettings& s);
ObjectEvidence object_evidence(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& rect, const FaceColour& c,
                               const PfpeSettings& s, int kernel);
cv::Mat object_mask(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& rect, const FaceColour& c,
                    const PfpeSettings& s, int kernel);

// --- blobs.cpp -------------------------------------------------------------------------

// A face-aligned frame: x toward the subject's left (image right when upright), y down the face.
struct FaceFrame {
  cv::Point2d origin{0, 0}, x{1, 0}, y{0, 1};
  cv::Point2d to_face(cv::Point2d p) const {
    const cv::Point2d d = p - origin;
    return {d.dot(x), d.dot(y)};
  }
  cv::Point2d to_image(cv::Point2d f) const { return origin + x * f.x + y * f.y; }
};

// One connected special object: its pixels (image coordinates) and summary.
struct Blob {
  std::vector<cv::Point> pixels;
  cv::Rect box;
  cv::Point2d centroid;
  int id = -1, parent_id = -1;  // detection: a brow-and-eye object's halves name it as parent
  int area() const { return static_cast<int>(pixels.size()); }
};

// Extent of a blob in face coordinates.
struct Extent {
  double s_min = 1e18, s_max = -1e18, t_min = 1e18, t_max = -1e18;
  double width() const { return s_max - s_min + 1; }
  double height() const { return t_max - t_min + 1; }
};

// The deepest dip of a profile: the interior local minimum lying deepest below the brightest
// value on each side (the dimmer of the two), and that depth (0 and no index: none).
struct Dip {
  std::optional<std::size_t> at;
  double depth = 0;
};

// The two ends of a blob along s (face coordinates): ends_of.
struct Ends {
  cv::Point2d low, high;  // s_min end, s_max end
};

double area_ratio(const Blob& a, const Blob& b);
Ends ends_of(const std::vector<cv::Point2d>& q, double band);
std::optional<std::pair<double, double>> column_edges(const std::vector<cv::Point2d>& q, double s0, double half_width);
void summarise(Blob& b);
std::vector<Blob> blobs_of(const cv::Mat& mask, const cv::Point& offset, int min_area);
void fill_holes(cv::Mat& mask);
Extent extent_of(const Blob& b, const FaceFrame& f);
std::vector<cv::Point2d> face_coords(const Blob& b, const FaceFrame& f);
cv::Point2d dark_centroid(const Blob& b, const cv::Mat& luma, double face_luma);
inline Vec2 vec(const cv::Point2d& p) { return {p.x, p.y}; }
cv::Rect grow(const cv::Rect& r, int m, const cv::Size& bounds);
cv::Rect window_rect(const FaceFrame& f, double s0, double s1, double t0, double t1, const cv::Size& bounds);
bool inside(const cv::Point2d& q, double s0, double s1, double t0, double t1);
Dip deepest_dip(const std::vector<double>& profile);
std::optional<std::vector<double>> median_row_profile(const cv::Mat& ycrcb, const FaceFrame& f, double s0, double s1,
                                                      double t0, double t1, std::size_t min_samples);
FaceFrame frame_from_eyes(const Blob& eye_r_blob, const Blob& eye_l_blob);
// The smallest object worth a look at eye distance d (0.08% of d squared, at least 3 px).
int min_object_area(double eye_distance);

// --- brows_eyes.cpp ----------------------------------------------------------------------

struct BrowPoints {
  cv::Point2d outer, mid, inner;
};
struct EyePoints {
  cv::Point2d outer, inner, upper, lower;
};

std::optional<std::pair<Blob, Blob>> split_brow_and_eye(const Blob& b, const FaceFrame& f);
BrowPoints brow_points(const Blob& b, const FaceFrame& f, bool right);
cv::Point2d extend_brow_tail(const BrowPoints& brow, const Blob& b, const cv::Mat& luma, double face_luma,
                             double max_px);
std::optional<EyePoints> eye_points(const Blob& b, const FaceFrame& f, bool right, const cv::Mat& ycrcb,
                                    const FaceColour& c, const PfpeSettings& s);
std::optional<Blob> brow_above(const cv::Mat& luma, const FaceFrame& f, const Blob& eye, double d,
                               const cv::Size& bounds);

// --- nose_mouth.cpp ----------------------------------------------------------------------

struct MouthPoints {
  cv::Point2d right, left, upper_r, upper_l, lower_r, lower_l;
};
// The nostrils and the mouth, below the eyes, where facial proportions put them. Works on
// full-frame masks or on a window.
struct LowerFace {
  Blob nostril_r, nostril_l, nostrils_union, mouth;
  bool nostrils_on_nose_base = false;  // no nostril objects: the darkest spots of the nose's base
};

std::optional<MouthPoints> mouth_points(const Blob& b, const FaceFrame& f, double offset, double midline_s);
std::optional<LowerFace> find_lower_face(const cv::Mat& ycrcb, const FaceFrame& f, double d, const FaceColour& c,
                                         const PfpeSettings& s, std::string& why, const cv::Mat& face_region = {});

// --- points.cpp --------------------------------------------------------------------------

enum BlobSlot { brow_r = 0, brow_l, eye_r, eye_l, nostrils, mouth };

// What one frame's features were, kept for the next frame's tracking search.
struct TrackedFeatures {
  FaceColour colour;
  FaceFrame frame;  // origin at the eyes' midpoint, x along the eye line
  double eye_distance = 0;
  std::array<Blob, 6> blobs;  // BlobSlot order
  cv::Rect face_box;
  int blackhat_kernel = 5;
  AssumptionReport assumptions;
};

// Everything from the found blobs: the points, their confidence, the assumptions; ok false
// (and why) when the features fail a check that a face's pass.
FaceAnalysis points_from(const TrackedFeatures& tf, const LowerFace& low, const cv::Mat& ycrcb, const cv::Mat& luma,
                         const PfpeSettings& s, std::string& why, bool& ok);

inline Error no_face(const std::string& why) { return make_error(ErrorCode::no_face, "no face: " + why); }

// --- detect.cpp --------------------------------------------------------------------------

// The eye detector's boxes in a face region's upper part. One run a frame when it can: the
// stricter region tolerances' regions lie inside the paper's, and take the boxes inside theirs.
struct EyeDetector {
  cv::CascadeClassifier* cascade = nullptr;  // null: off
  struct Search {
    cv::Rect region;
    std::vector<cv::Rect> boxes;
  };
  std::vector<Search> searches;  // this frame's runs
  std::vector<cv::Rect> boxes(const cv::Mat& luma, const cv::Rect& face_box);
};

struct DetectedFace {
  FaceAnalysis analysis;
  TrackedFeatures features;
};

// The paper's steps 2-5 on one frame (converted to YCrCb, and its luma) whose `centre` has
// the face colour `colour`, with face-coloured meaning within `region_tolerance` of it.
Result<DetectedFace> detect_face(const cv::Mat& ycrcb, const cv::Mat& luma, const cv::Rect& centre,
                                 const FaceColour& colour, const PfpeSettings& s, int region_tolerance,
                                 EyeDetector& eye_detector);

}  // namespace mbasic::encoder::pfpe

namespace mbasic::encoder {

// extractor.cpp's state; detect.cpp's PfpeExtractor::detect reads and sets the track.
struct PfpeExtractor::State {
  std::optional<pfpe::TrackedFeatures> last;
  int frames_since_detection = 0;
  cv::Mat ycrcb, luma;  // tracking's frame buffers, converted only where it searches
  cv::Rect last_work;
  int region_tolerance = 0;  // the face region's chroma tolerance that last found a face (0: none)
  // Background re-detection: the extractor that runs it (its own state, touched by the
  // worker only while `pending` runs) and its outcome, the features in frame coordinates
  // (none: no face in the crop). Declared in this order so `pending` is waited for first.
  std::unique_ptr<PfpeExtractor> background;
  std::future<std::optional<pfpe::TrackedFeatures>> pending;
  bool pending_stale = false;  // a detection in this thread since it started: its answer is older
  std::uint64_t background_adopted = 0;
  cv::CascadeClassifier eye_cascade;  // empty: the eye detector fallback is off
};

}  // namespace mbasic::encoder
