#include "handtrack/solid.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>

namespace handtrack {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Ray p(t) = t * dir against a cone frustum: lateral surface
// rho(h)^2 = (ra + k h)^2 for 0 <= h <= L, plus the two flat caps.
double frustum_entry(const Solid& s, const Eigen::Vector3d& dir) {
  const Eigen::Vector3d axis = s.b - s.a;
  const double length = axis.norm();
  if (length <= 0) return kInf;
  const Eigen::Vector3d u = axis / length;
  const double k = (s.rb - s.ra) / length;
  // h(t) = (t dir - a).u = t du - au ; radial vector w(t) = t dir - a - h(t) u.
  const double du = dir.dot(u), au = -s.a.dot(u);
  const Eigen::Vector3d wd = dir - du * u;           // d w / dt
  const Eigen::Vector3d w0 = -s.a + s.a.dot(u) * u;  // w(0)
  // |w(t)|^2 - (ra + k h(t))^2 = 0 ; h(t) = du t + au
  const double r0 = s.ra + k * au, r1 = k * du;  // radius(t) = r0 + r1 t
  const double A = wd.squaredNorm() - r1 * r1;
  const double B = 2 * (wd.dot(w0) - r0 * r1);
  const double C = w0.squaredNorm() - r0 * r0;
  double best = kInf;
  auto consider_lateral = [&](double t) {
    const double h = du * t + au;
    if (t > 0 && h >= 0 && h <= length && r0 + r1 * t >= 0) best = std::min(best, t);
  };
  if (std::abs(A) > 1e-12) {
    const double disc = B * B - 4 * A * C;
    if (disc >= 0) {
      const double sq = std::sqrt(disc);
      consider_lateral((-B - sq) / (2 * A));
      consider_lateral((-B + sq) / (2 * A));
    }
  } else if (std::abs(B) > 1e-12) {
    consider_lateral(-C / B);
  }
  // Caps: plane h = 0 (radius ra) and h = L (radius rb).
  if (std::abs(du) > 1e-12) {
    for (int end = 0; end < 2; ++end) {
      const double h = end ? length : 0.0;
      const double t = (h - au) / du;
      if (t <= 0) continue;
      const double r = end ? s.rb : s.ra;
      if ((t * dir - (s.a + h * u)).squaredNorm() <= r * r) best = std::min(best, t);
    }
  }
  return best;
}

// Ray against a convex prism: clip t against the six face half-spaces.
double slab_entry(const Solid& s, const Eigen::Vector3d& dir) {
  const auto& c = s.corners;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const auto& p : c) centre += p;
  centre /= 8.0;
  double t_in = 0, t_out = kInf;
  auto clip = [&](const Eigen::Vector3d& p0, const Eigen::Vector3d& p1, const Eigen::Vector3d& p2) {
    Eigen::Vector3d n = (p1 - p0).cross(p2 - p0);
    if (n.dot(centre - p0) > 0) n = -n;  // outward normal
    // inside: n.(t dir - p0) <= 0
    const double nd = n.dot(dir), np = n.dot(p0);
    if (std::abs(nd) < 1e-15) {
      if (-np > 0) t_out = -kInf;  // parallel and outside
      return;
    }
    const double t = np / nd;
    if (nd > 0)
      t_out = std::min(t_out, t);
    else
      t_in = std::max(t_in, t);
  };
  clip(c[0], c[1], c[2]);
  clip(c[4], c[5], c[6]);
  for (int i = 0; i < 4; ++i) clip(c[i], c[(i + 1) % 4], c[4 + i]);
  return (t_in <= t_out && t_in > 0) ? t_in : kInf;
}

}  // namespace

double Solid::entry_depth(const Eigen::Vector3d& dir) const {
  return kind == Kind::kFrustum ? frustum_entry(*this, dir) : slab_entry(*this, dir);
}

}  // namespace handtrack
