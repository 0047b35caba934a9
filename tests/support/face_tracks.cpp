#include "face_tracks.hpp"

#include <cmath>
#include <random>

namespace mbasic::testing {
namespace {
using P = FeaturePointId;
}

const std::array<Vec3, kFeaturePointCount>& stand_in_face_points() noexcept {
  // Head frame: X subject's left, Y up, Z out of the face; origin between the outer eye
  // corners. Proportions of an adult face.
  static const std::array<Vec3, kFeaturePointCount> pts = [] {
    std::array<Vec3, kFeaturePointCount> p{};
    auto pair = [&p](P right, P left, double x, double y, double z) {
      p[index(right)] = Vec3(-x, y, z);
      p[index(left)] = Vec3(x, y, z);
    };
    pair(P::brow_r_outer, P::brow_l_outer, 50, 14, -4);
    pair(P::brow_r_mid, P::brow_l_mid, 32, 24, 9);
    pair(P::brow_r_inner, P::brow_l_inner, 12, 18, 14);
    pair(P::eye_r_outer, P::eye_l_outer, 45, 0, 0);
    pair(P::eye_r_inner, P::eye_l_inner, 15, 0, 8);
    pair(P::lid_r_upper, P::lid_l_upper, 30, 5, 9);
    pair(P::lid_r_lower, P::lid_l_lower, 30, -4, 8);
    pair(P::nostril_r, P::nostril_l, 12, -45, 18);
    pair(P::mouth_r, P::mouth_l, 25, -68, 6);
    pair(P::lip_upper_r, P::lip_upper_l, 8, -62, 17);
    pair(P::lip_lower_r, P::lip_lower_l, 8, -76, 15);
    p[index(P::chin)] = Vec3(0, -112, 8);
    return p;
  }();
  return pts;
}

std::vector<TrackFrame> make_face_tracks(const TrackSettings& s) {
  const auto cam = PinholeCamera::create(800.0, 640, 480).value();
  std::mt19937 rng(s.seed);
  std::normal_distribution<double> noise(0.0, s.jitter_px);
  std::uniform_real_distribution<double> phase(0.0, 2.0 * kPi);
  const double ph[6] = {phase(rng), phase(rng), phase(rng), phase(rng), phase(rng), phase(rng)};
  const auto n = static_cast<std::size_t>(s.seconds * s.fps);
  std::vector<TrackFrame> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double t = i / s.fps;
    // Speech: syllables at 3-5 Hz, pauses every few seconds.
    const double syllables = 0.5 + 0.5 * std::sin(2 * kPi * 4.1 * t + ph[0]) * std::sin(2 * kPi * 0.9 * t + ph[1]);
    const double talking = std::sin(2 * kPi * t / 7.0 + ph[2]) > -0.3 ? 1.0 : 0.0;
    const double jaw = talking * std::max(0.0, syllables);
    const double smile = 0.5 + 0.5 * std::sin(2 * kPi * t / 13.0 + ph[3]);
    const double brow = std::max(0.0, std::sin(2 * kPi * t / 9.0 + ph[4]));
    const double blink_phase = std::fmod(t + ph[5], 3.7);
    const double blink = blink_phase < 0.15 ? std::sin(kPi * blink_phase / 0.15) : 0.0;

    auto pts = stand_in_face_points();
    auto move = [&pts](P id, double dx, double dy, double dz) { pts[index(id)] += Vec3(dx, dy, dz); };
    move(P::lip_lower_r, 0, -12 * jaw, -2 * jaw);
    move(P::lip_lower_l, 0, -12 * jaw, -2 * jaw);
    move(P::chin, 0, -16 * jaw, -4 * jaw);
    move(P::mouth_r, -6 * smile, 4 * smile - 3 * jaw, -2 * smile);
    move(P::mouth_l, 6 * smile, 4 * smile - 3 * jaw, -2 * smile);
    move(P::lip_upper_r, -2 * smile, 1.5 * smile, 0);
    move(P::lip_upper_l, 2 * smile, 1.5 * smile, 0);
    for (P b : {P::brow_r_outer, P::brow_l_outer, P::brow_r_mid, P::brow_l_mid, P::brow_r_inner, P::brow_l_inner})
      move(b, 0, 6 * brow, 0);
    move(P::lid_r_upper, 0, -8 * blink, 0);
    move(P::lid_l_upper, 0, -8 * blink, 0);

    TrackFrame f;
    f.pose = HeadPose::from_euler_deg(
        25 * std::sin(2 * kPi * t / 8.0), 8 * std::sin(2 * kPi * t / 5.3), 5 * std::sin(2 * kPi * t / 7.0),
        Vec3(20 * std::sin(t / 3.0), 10 * std::sin(t / 4.0), 600 + 50 * std::sin(t / 11.0)));
    f.timestamp_90k = static_cast<std::uint32_t>(std::llround(t * 90000.0));
    for (std::size_t k = 0; k < kFeaturePointCount; ++k) {
      const auto id = static_cast<FeaturePointId>(k);
      if (id == P::chin && !s.with_chin) continue;
      const auto px = cam.project(f.pose.head_to_camera.apply(pts[k]));
      if (!px) continue;
      f.truth.set(id, *px, 1.0f);
      f.points.set(id, *px + Vec2(noise(rng), noise(rng)), 1.0f);
    }
    out.push_back(f);
  }
  return out;
}

void add_lip_contour(FeaturePointSet& p) {
  const Vec2 r = p.at(FeaturePointId::mouth_r), l = p.at(FeaturePointId::mouth_l);
  const Vec2 up = 0.5 * (p.at(FeaturePointId::lip_upper_r) + p.at(FeaturePointId::lip_upper_l)) - 0.5 * (r + l);
  const Vec2 down = 0.5 * (p.at(FeaturePointId::lip_lower_r) + p.at(FeaturePointId::lip_lower_l)) - 0.5 * (r + l);
  for (std::size_t k = 0; k < kLipContourCount; ++k) {
    const double t = (k % kLipContourPerLip + 0.5) / kLipContourPerLip, bulge = 4 * t * (1 - t);
    p.set(lip_contour_id(k), r + (l - r) * t + (k < kLipContourPerLip ? up : down) * bulge);
  }
}

void add_irises(FeaturePointSet& p, double t_s) {
  using P = FeaturePointId;
  const int glance = static_cast<int>(std::floor(t_s * 2.0));
  const double dx = 0.08 * ((glance * 7) % 5 - 2), dy = 0.04 * ((glance * 3) % 3 - 1);
  const auto iris = [&](P outer, P inner) {
    const Vec2 a = p.at(outer), b = p.at(inner), d = b - a;
    return 0.5 * (a + b) + dx * d + dy * Vec2(-d.y, d.x);
  };
  p.set(P::iris_r, iris(P::eye_r_outer, P::eye_r_inner));
  p.set(P::iris_l, iris(P::eye_l_inner, P::eye_l_outer));
}

void add_extensions(FeaturePointSet& p, PointProfile profile, double t_s) {
  if (has_lip_contour(profile)) add_lip_contour(p);
  if (has_eyes(profile)) add_irises(p, t_s);
}

}  // namespace mbasic::testing
