#pragma once
// The feature point vocabulary: the 22 points of the paper plus the optional chin, in the
// order of ../shared/FEATURE-POINTS.md, and the lip contour's 16 places that point profile 1
// adds. This table is the one definition that the analyzer, the wire format and the
// synthesizer share; the wire order is the id order.

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>

#include <nlohmann/json_fwd.hpp>

#include "mbasic/common/geometry.hpp"
#include "mbasic/common/result.hpp"

namespace mbasic {

enum class FeaturePointId : std::uint8_t {
  brow_r_outer = 0,
  brow_l_outer,
  brow_r_mid,
  brow_l_mid,
  brow_r_inner,
  brow_l_inner,
  eye_r_outer,
  eye_l_outer,
  eye_r_inner,
  eye_l_inner,
  lid_r_upper,
  lid_l_upper,
  lid_r_lower,
  lid_l_lower,
  nostril_r,
  nostril_l,
  mouth_r,
  mouth_l,
  lip_upper_r,
  lip_upper_l,
  lip_lower_r,
  lip_lower_l,
  chin,
  // Profile 1: the outer lip contour, 8 places on the upper lip and 8 on the lower, evenly
  // spaced by arc length between the corners (place k of 8 at (k - 0.5) / 8 of the way from
  // the right corner to the left); the tracker and the head model both place them so.
  lip_contour_first = 23,
  // The eyes' extension (profile bit 1): each iris's centre in the image, where the eye looks.
  iris_r = 39,
  iris_l = 40,
};

inline constexpr std::size_t kCorePointCount = 22;     // ids 0..21, always sent
inline constexpr std::size_t kFeaturePointCount = 23;  // plus the optional chin: profile 0
inline constexpr std::size_t kLipContourCount = 16;    // 8 upper (ids 23..30), 8 lower (31..38)
inline constexpr std::size_t kLipContourPerLip = 8;
// The face's shape: the 23 and the lip contour, what a head model places on its skin.
inline constexpr std::size_t kShapePointCount = kFeaturePointCount + kLipContourCount;
inline constexpr std::size_t kIrisCount = 2;                                  // ids 39 (right), 40 (left)
inline constexpr std::size_t kMaxPointCount = kShapePointCount + kIrisCount;  // every extension

// Which points travel (docs/protocol.md section 7): the paper's 22 and the chin, and two
// extensions, each a bit of the profile: bit 0 the lip contour, bit 1 the eyes (the irises).
// The extensions do not nest: a decoder says which it decodes (Hello), and a stream may carry
// any of them. 0 and 1 are the profiles of before the eyes, bit for bit.
enum class PointProfile : std::uint8_t { paper = 0, lip_contour = 1, eyes = 2, lip_contour_eyes = 3 };
inline constexpr unsigned kMaxPointProfile = 3;
inline constexpr unsigned kProfileLipContourBit = 1, kProfileEyesBit = 2;
constexpr bool has_lip_contour(PointProfile p) noexcept { return static_cast<unsigned>(p) & kProfileLipContourBit; }
constexpr bool has_eyes(PointProfile p) noexcept { return static_cast<unsigned>(p) & kProfileEyesBit; }
// Whether a decoder of profile `decodes` decodes a stream of profile `stream`: every
// extension of the stream among the decoder's.
constexpr bool profile_decodes(PointProfile decodes, PointProfile stream) noexcept {
  return (static_cast<unsigned>(stream) & ~static_cast<unsigned>(decodes)) == 0;
}
constexpr PointProfile with_eyes(PointProfile p, bool eyes) noexcept {
  return static_cast<PointProfile>((static_cast<unsigned>(p) & kProfileLipContourBit) | (eyes ? kProfileEyesBit : 0u));
}
constexpr std::size_t point_count(PointProfile p) noexcept {
  return kFeaturePointCount + (has_lip_contour(p) ? kLipContourCount : 0) + (has_eyes(p) ? kIrisCount : 0);
}
// The profile's points in their wire order: the 23, the lip contour's 16, the irises
// (k < point_count(p)); and the id mask they make.
constexpr std::size_t profile_point(PointProfile p, std::size_t k) noexcept {
  return k < kFeaturePointCount || has_lip_contour(p) ? k : k + kLipContourCount;
}
constexpr std::uint64_t profile_mask(PointProfile p) noexcept {
  std::uint64_t m = (std::uint64_t{1} << (has_lip_contour(p) ? kShapePointCount : kFeaturePointCount)) - 1u;
  if (has_eyes(p)) m |= std::uint64_t{3} << kShapePointCount;
  return m;
}
std::string_view to_string(PointProfile p) noexcept;
// "0" to "3", "paper", "lip_contour", "eyes" or "lip_contour+eyes" (a command line's --profile).
Result<PointProfile> point_profile_from_name(std::string_view name);
// The id of lip contour place k (0..15: upper right to left, then lower right to left).
constexpr FeaturePointId lip_contour_id(std::size_t k) noexcept {
  return static_cast<FeaturePointId>(kFeaturePointCount + k);
}

// Which part of the face a point belongs to; evaluation reports errors per group.
enum class PointGroup : std::uint8_t { brows, eyes, lids, nostrils, mouth, chin, lip_contour, irises };

struct FeaturePointInfo {
  FeaturePointId id;
  std::string_view name;  // identifier in code, JSON and docs
  char letter;            // the paper's letter (S-X and Z are this project's)
  PointGroup group;
  std::string_view description;
  // Nearest iBUG-68 landmarks (0-based, dlib numbering); the point is their mean.
  std::array<std::int8_t, 2> ibug68;  // second entry -1 when a single landmark
  bool optional;                      // the chin and the lip contour
  // Rigid points move with the skull, not with expressions; the pose solvers use them.
  bool rigid;
};

// The paper's 23 (profile 0), and every point of every profile (the irises last).
const std::array<FeaturePointInfo, kFeaturePointCount>& feature_point_table() noexcept;
const std::array<FeaturePointInfo, kMaxPointCount>& all_points_table() noexcept;
const FeaturePointInfo& info(FeaturePointId id) noexcept;
std::optional<FeaturePointId> feature_point_from_name(std::string_view name) noexcept;
std::string_view to_string(PointGroup group) noexcept;

constexpr std::size_t index(FeaturePointId id) noexcept { return static_cast<std::size_t>(id); }

// One frame's (or image's) points in pixels: origin top-left, x right, y down.
// A point is meaningful only where valid; invalid points hold (0, 0).
// The lip contour (ids 23..38) and the irises (39, 40) are there when an analyzer measures
// them; a profile without their extension does not send them.
struct FeaturePointSet {
  std::array<Vec2, kMaxPointCount> position{};
  std::array<float, kMaxPointCount> confidence{};  // 0..1, from the analyzer
  std::uint64_t valid_mask = 0;                    // bit i = point i is valid

  bool valid(FeaturePointId id) const noexcept { return (valid_mask >> index(id)) & 1u; }
  bool valid(std::size_t i) const noexcept { return (valid_mask >> i) & 1u; }
  const Vec2& at(FeaturePointId id) const noexcept { return position[index(id)]; }
  void set(FeaturePointId id, Vec2 p, float conf = 1.0f) noexcept {
    position[index(id)] = p;
    confidence[index(id)] = conf;
    valid_mask |= std::uint64_t{1} << index(id);
  }
  void clear(FeaturePointId id) noexcept;
  // All 22 core points valid (the chin may be missing).
  bool core_complete() const noexcept;
  // All 16 places of the lip contour valid (an analyzer gives all or none).
  bool lip_contour_complete() const noexcept;
  // Both irises valid.
  bool irises_complete() const noexcept;
  // The points a profile carries (the others cleared).
  FeaturePointSet restricted_to(PointProfile p) const noexcept;
  std::size_t valid_count() const noexcept;

  // The paper's derived points: M = (A + B) / 2, N = (E + F) / 2; empty if an input is missing.
  std::optional<Vec2> point_m() const noexcept;
  std::optional<Vec2> point_n() const noexcept;
};

// Checks data from outside: valid points finite, confidences in [0, 1], no bits set past the
// last point (the left iris). On error, says which point is wrong.
Result<void> validate(const FeaturePointSet& points);

// The JSON form of ../shared/FEATURE-POINTS.md (the analyzer's --json line).
nlohmann::json to_json(const FeaturePointSet& points, std::string_view image_name);
// Parses that form back; rejects unknown point names, non-numeric or non-finite coordinates.
Result<FeaturePointSet> feature_points_from_json(const nlohmann::json& j);

}  // namespace mbasic
