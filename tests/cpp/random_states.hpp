// Random hand states for the C++ tests.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <random>

#include "handtrack/state.hpp"

namespace handtrack::test_states {

using State = std::array<double, kStateDim>;

// A hand in view: rotation uniform on SO(3), the wrist z_lo..z_hi mm away
// near the optical axis; the fingers left at zero.
inline State random_global(std::mt19937& rng, double z_lo = 300, double z_hi = 500) {
  State x{};
  std::normal_distribution<double> g(0, 1);
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  q.normalize();
  const Eigen::Vector3d r = axis_angle_from_rotation(q.toRotationMatrix());
  for (int i = 0; i < 3; ++i) x[size_t(i)] = r[i];
  x[3] = 20 * g(rng);
  x[4] = 20 * g(rng);
  x[5] = std::uniform_real_distribution<double>(z_lo, z_hi)(rng);
  return x;
}

// Every finger angle uniform within its limits.
inline void random_fingers(State& x, std::mt19937& rng) {
  for (int i = kFingerOffset; i < kStateDim; ++i)
    x[size_t(i)] = std::uniform_real_distribution<double>(dof_lower()[i], dof_upper()[i])(rng);
}

}  // namespace handtrack::test_states
