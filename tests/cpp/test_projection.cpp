// Projection: the direct frustum outline (lateral tangent points and the cap
// arcs between them) against the general convex hull of dense (64-point) cap
// polygons (ProjectionConfig::general_hull), over random in-limit states and
// camera poses, end-on and edge-on views and solids at the near plane.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

#include "handtrack/hand_model.hpp"
#include "handtrack/projection.hpp"
#include "handtrack/state.hpp"

using namespace handtrack;

namespace {

using State = std::array<double, kStateDim>;

// Finger angles uniform within the limits; rotation uniform on SO(3); the
// wrist at 120..900 mm, anywhere from the image centre to well outside it.
State random_state(std::mt19937& rng) {
  State x{};
  for (int i = kFingerOffset; i < kStateDim; ++i)
    x[i] = std::uniform_real_distribution<double>(dof_lower()[i], dof_upper()[i])(rng);
  std::normal_distribution<double> g(0, 1);
  Eigen::Quaterniond q(g(rng), g(rng), g(rng), g(rng));
  q.normalize();
  const Eigen::Vector3d r = axis_angle_from_rotation(q.toRotationMatrix());
  const double z = std::uniform_real_distribution<double>(120, 900)(rng);
  std::uniform_real_distribution<double> off(-0.7, 0.7);
  x[0] = r.x();
  x[1] = r.y();
  x[2] = r.z();
  x[3] = off(rng) * z;
  x[4] = off(rng) * z;
  x[5] = z;
  return x;
}

// Moves the whole hand (rotation kept) so that solid `si`'s point `anchor`
// (0: proximal cap centre, 1: distal, 0.5: middle) ends at distance `d` along
// a viewing ray that makes angle `tilt` with the solid's axis (0: end-on);
// with tilt = pi/2 and anchor 0 or 1 the cap's plane passes through the
// camera centre (the cap is seen exactly edge-on). The ray's direction is
// random within the field of view.
State view_solid(const HandModel& model, State x, int si, double anchor, double tilt, double d,
                 std::mt19937& rng) {
  HandPose pose;
  model.forward(x.data(), pose);
  const Solid& s = pose.solids[si];
  const Eigen::Vector3d u = (s.b - s.a).normalized();
  const Eigen::Vector3d p = s.a + anchor * (s.b - s.a);
  // A ray direction at angle `tilt` from u.
  const Eigen::Vector3d w = u.unitOrthogonal();
  std::uniform_real_distribution<double> ua(0, 2 * M_PI);
  const double phi = ua(rng);
  const Eigen::Vector3d v = (w * std::cos(phi) + u.cross(w) * std::sin(phi)).normalized();
  const Eigen::Vector3d ray = std::cos(tilt) * u + std::sin(tilt) * v;
  // Translate so that p = d * ray, then rotate everything about the camera
  // centre so the ray points into the image (this keeps the angle to u).
  const Eigen::Vector3d shift = d * ray - p;
  std::uniform_real_distribution<double> uf(-0.4, 0.4);
  const Eigen::Vector3d target = Eigen::Vector3d(uf(rng), uf(rng), 1).normalized();
  const Eigen::Matrix3d Q = Eigen::Quaterniond::FromTwoVectors(ray, target).toRotationMatrix();
  const Eigen::Matrix3d R = Q * rotation_from_axis_angle({x[0], x[1], x[2]});
  const Eigen::Vector3d t = Q * (Eigen::Vector3d(x[3], x[4], x[5]) + shift);
  const Eigen::Vector3d r = axis_angle_from_rotation(R);
  for (int i = 0; i < 3; ++i) {
    x[i] = r[i];
    x[3 + i] = t[i];
  }
  // The construction did what it says.
  model.forward(x.data(), pose);
  const Solid& s2 = pose.solids[si];
  const Eigen::Vector3d u2 = (s2.b - s2.a).normalized();
  const Eigen::Vector3d p2 = s2.a + anchor * (s2.b - s2.a);
  EXPECT_NEAR(p2.norm(), d, 1e-9 * d);
  EXPECT_NEAR(u2.dot(p2.normalized()), std::cos(tilt), 1e-12);
  EXPECT_NEAR(u2.cross(p2.normalized()).norm(), std::sin(tilt), 1e-12);
  return x;
}

struct Counts {
  int compared = 0, projected_solids = 0, direct_vertices = 0, failures = 0;
  double worst_ratio = 0;  // of a distance to its bound
};

// Perspective spaces a cap polygon's image unevenly (most near the camera),
// so the sagitta of the bounding radius is not a strict bound: twice it. A
// wrong arc is off by the cap's diameter, several times more.
constexpr double kSlack = 2.0;

// Distance from p to the boundary of polygon o.
double boundary_distance(const Outline& o, const Eigen::Vector2d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i < o.size; ++i) {
    const Eigen::Vector2d& a = o.px[i];
    const Eigen::Vector2d d = o.px[i + 1 == o.size ? 0 : i + 1] - a;
    const double t =
        d.squaredNorm() > 0 ? std::clamp((p - a).dot(d) / d.squaredNorm(), 0.0, 1.0) : 0;
    best = std::min(best, (a + t * d - p).norm());
  }
  return best;
}

// How far an m-gon inscribed in the solid's cap circles can lie from them in
// the image: a bound on the caps' image radius (their bounding spheres, as
// Projector::cap_points takes it) times the sagitta 1 - cos(pi / m).
double sagitta_px(const Solid& s, const Camera& cam, int m) {
  auto radius_px = [](const Eigen::Vector3d& c, double r) {
    const double z = c.z() - r;
    return r * c.norm() / (z * c.z());
  };
  return std::max(cam.fx, cam.fy) * std::max(radius_px(s.a, s.ra), radius_px(s.b, s.rb)) *
         (1 - std::cos(M_PI / m));
}

// The direct outlines of `direct` (circle_points m) for state x: convex,
// counter-clockwise and within the two polygons' sagittas of the general hull
// of `dense`'s 64-point caps (both inscribed in the true outline), both ways:
// each polygon's vertices near the other's boundary. The same solids are
// dropped at the near plane.
void expect_close(const Projector& direct, const Projector& dense, const State& x,
                  const std::string& what, Counts& counts) {
  if (x[5] < dof_lower()[5]) return;  // wrist behind the camera: not a valid state
  ProjectedHand a, b;
  direct.project(x.data(), a);
  dense.project(x.data(), b);
  ++counts.compared;
  auto fail = [&](const std::string& msg) {
    if (++counts.failures <= 10) ADD_FAILURE() << what << ": " << msg;
  };
  const int m = direct.config().circle_points;
  for (int si = 1; si < kNumSolids; ++si) {  // the frustums
    const Outline &p = a.outlines[si], &q = b.outlines[si];
    const std::string tag = "solid " + std::to_string(si);
    if ((p.size >= 3) != (q.size >= 3)) {
      fail(tag + ": projected by one and not the other");
      continue;
    }
    if (p.size < 3) continue;
    ++counts.projected_solids;
    counts.direct_vertices += p.size;
    for (int i = 0; i < p.size; ++i) {
      const Eigen::Vector2d &u = p.px[i], &v = p.px[i + 1 == p.size ? 0 : i + 1],
                            &w = p.px[(i + 2) % p.size];
      if ((v - u).x() * (w - u).y() - (v - u).y() * (w - u).x() < -1e-9 * (1 + p.perimeter_px)) {
        fail(tag + ": not convex counter-clockwise at vertex " + std::to_string(i));
        break;
      }
    }
    const Solid& s = a.pose.solids[si];
    const double fine = sagitta_px(s, direct.camera(), 64),
                 coarse = sagitta_px(s, direct.camera(), m);
    double worst_in = 0, worst_out = 0;
    for (int i = 0; i < p.size; ++i) worst_in = std::max(worst_in, boundary_distance(q, p.px[i]));
    for (int i = 0; i < q.size; ++i) worst_out = std::max(worst_out, boundary_distance(p, q.px[i]));
    const double bound = coarse + fine, worst = std::max(worst_in, worst_out);
    counts.worst_ratio = std::max(counts.worst_ratio, worst / bound);
    if (worst > kSlack * bound + 1e-6)
      fail(tag + ": " + std::to_string(worst_in) + " / " + std::to_string(worst_out) +
           " px from the dense hull / it from this, bound " + std::to_string(bound));
  }
}

struct Scene {
  HandModel model{HandShape::from_hand_length(185)};
  Camera cam{320, 240, 300, 300, 159.5, 119.5};
  ProjectionConfig direct_cfg, dense_cfg;
  Scene(int circle_points = 16) {
    direct_cfg.circle_points = circle_points;
    dense_cfg.circle_points = 64;
    direct_cfg.circle_tolerance_px = dense_cfg.circle_tolerance_px = 0;  // every cap m points
    dense_cfg.general_hull = true;
  }
};

}  // namespace

TEST(FrustumOutline, MatchesDenseGeneralHullOnRandomStatesAndCameraPoses) {
  for (int m : {4, 7, 16, 33, 64}) {
    Scene st(m);
    Projector direct(st.model, st.cam, st.direct_cfg), dense(st.model, st.cam, st.dense_cfg);
    std::mt19937 rng(1234 + m);
    Counts counts;
    const int n = m == 16 ? 3000 : 500;
    for (int i = 0; i < n; ++i)
      expect_close(direct, dense, random_state(rng),
                   "m=" + std::to_string(m) + " state " + std::to_string(i), counts);
    EXPECT_EQ(counts.failures, 0) << "m=" << m;
    std::printf("m=%d: worst distance / bound %.3f, %.1f vertices per outline\n", m,
                counts.worst_ratio, double(counts.direct_vertices) / counts.projected_solids);
    EXPECT_GT(counts.projected_solids, 10 * counts.compared);  // most solids in front
    // About half of each cap polygon plus the four tangent points.
    EXPECT_LE(double(counts.direct_vertices) / counts.projected_solids, m + 4) << "m=" << m;
  }
}

TEST(FrustumOutline, MatchesDenseGeneralHullEndOnEdgeOnAndNearPlane) {
  Scene st;
  Projector direct(st.model, st.cam, st.direct_cfg), dense(st.model, st.cam, st.dense_cfg);
  std::mt19937 rng(99);
  std::uniform_int_distribution<int> solid(1, kNumSolids - 1);
  Counts counts;
  // Tilts from exactly end-on / edge-on to a few degrees off, both signs.
  const double tilts[] = {0, 1e-12, 1e-9, 1e-6, 1e-4, 1e-2, 0.05};
  for (int i = 0; i < 250; ++i) {
    const State x = random_state(rng);
    const int si = solid(rng);
    const double d = std::uniform_real_distribution<double>(60, 700)(rng);
    for (double t : tilts) {
      const std::string tag = "state " + std::to_string(i) + " solid " + std::to_string(si);
      // End-on (the axis along the viewing ray), from either side.
      expect_close(direct, dense, view_solid(st.model, x, si, 0.5, t, d, rng),
                   tag + " end-on tilt " + std::to_string(t), counts);
      expect_close(direct, dense, view_solid(st.model, x, si, 0.5, M_PI - t, d, rng),
                   tag + " end-on (distal first) tilt " + std::to_string(t), counts);
      // A cap seen edge-on (its plane through the camera centre).
      expect_close(direct, dense, view_solid(st.model, x, si, 0, M_PI / 2 - t, d, rng),
                   tag + " proximal cap edge-on " + std::to_string(t), counts);
      expect_close(direct, dense, view_solid(st.model, x, si, 1, M_PI / 2 + t, d, rng),
                   tag + " distal cap edge-on " + std::to_string(t), counts);
    }
    // Solids straddling and just beyond the near plane (10 mm).
    for (double dn : {9.0, 10.0, 10.5, 12.0, 20.0})
      expect_close(direct, dense, view_solid(st.model, x, si, 0.5, 0.3, dn, rng),
                   "state " + std::to_string(i) + " near plane " + std::to_string(dn), counts);
  }
  EXPECT_EQ(counts.failures, 0);
  std::printf("worst distance / bound %.3f\n", counts.worst_ratio);
  EXPECT_GT(counts.compared, 7000);
}

TEST(FrustumOutline, GeneralHullIsTheDocumentedDefaultOff) {
  EXPECT_FALSE(ProjectionConfig().general_hull);
}
