#pragma once
// Where the eyes look (the eyes' extension, docs/protocol.md section 7): both eyeballs turn
// together about their centres, and each iris's centre lies on its eyeball's front along the
// gaze. The synthetic camera films a gaze with these (its truth: the irises' image points);
// the decoder reads the gaze back from the irises it receives and turns the head's eyes.

#include <array>
#include <optional>
#include <vector>

#include <glm/vec3.hpp>

#include "mbasic/common/camera.hpp"
#include "mbasic/common/geometry.hpp"
#include "mbasic/common/head_model.hpp"

namespace mbasic {

// Degrees, in the head's frame: yaw about +y (positive: toward the subject's left, as
// HeadPose's yaw), then pitch about +x (positive: down, as HeadPose's pitch).
struct Gaze {
  double yaw_deg = 0, pitch_deg = 0;
};

// A human eye's range: about 45 degrees to either side and 40 up and down at the extremes
// (Leigh and Zee), but people turn their head past about 30 and rarely hold the eyes beyond;
// a display past that reads as a squint, so the gaze stops there.
inline constexpr double kGazeMaxSideDeg = 30;
inline constexpr double kGazeMaxUpDeg = 25;
inline constexpr double kGazeMaxDownDeg = 30;
Gaze clamped(const Gaze& gaze) noexcept;

// The eyeballs' rotation in the head frame: Ry(yaw) Rx(pitch).
Mat3 gaze_rotation(const Gaze& gaze) noexcept;

// Turns the eyeball vertices of positions (a deformed copy of head.positions, same size)
// about each eye's centre; a neutral gaze leaves them.
void turn_eyes(const HeadModel& head, const Gaze& gaze, std::vector<glm::vec3>& positions);

// Each iris's centre (right, left; head frame, mm) at a gaze: the eyeball's front, where the
// renderers paint the pupil.
std::array<Vec3, 2> iris_centres(const HeadModel& head, const Gaze& gaze);

// One eye's gaze from its iris seen in an image: the ray through the iris's pixel meets the
// eyeball (centre in the camera frame, radius in mm); the point met, back in the head frame
// (head_to_camera's rotation), gives the eye's direction. Where the ray misses the eyeball (an
// iris a pose places outside it), the point of the eyeball nearest the ray. Not clamped.
std::optional<Gaze> gaze_from_iris(const PinholeCamera& camera, const Mat3& head_to_camera, const Vec3& centre_camera,
                                   double radius_mm, const Vec2& iris_px);

}  // namespace mbasic
