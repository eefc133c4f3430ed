// The solids the hand is built from: cone frustums (truncated cylinders with
// two radii, one per phalanx) and a slab (the palm). Camera frame, mm.
#pragma once

#include <Eigen/Core>
#include <array>

namespace handtrack {

struct Solid {
  enum class Kind { kFrustum, kSlab };
  Kind kind = Kind::kFrustum;

  // Frustum: axis from `a` (proximal) to `b` (distal), radius ra at a, rb at b.
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
  double ra = 0, rb = 0;

  // Slab: a prism; corners[0..3] one face, corners[4..7] the other, in the
  // same order, the face a convex quadrilateral.
  std::array<Eigen::Vector3d, 8> corners{};

  // Distance along the viewing ray (camera at the origin, direction
  // `dir` with dir.z() == 1, so the distance is the camera-frame depth z) at
  // which the ray enters the solid; +inf if it misses.
  double entry_depth(const Eigen::Vector3d& dir) const;
};

}  // namespace handtrack
