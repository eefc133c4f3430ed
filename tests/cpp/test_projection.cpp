// Projection: the direct frustum outline (merge of the two convex cap
// polygons) against the general convex hull of the same points
// (ProjectionConfig::general_hull), over random in-limit states and camera
// poses, end-on and edge-on views and solids at the near plane.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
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
  int compared = 0, projected_solids = 0, failures = 0;
};

// Outlines and edge samples of `fast` and `general` agree for state x.
void expect_same(const Projector& fast, const Projector& general, const State& x,
                 const std::string& what, Counts& counts) {
  if (x[5] < dof_lower()[5]) return;  // wrist behind the camera: not a valid state
  ProjectedHand a, b;
  fast.project(x.data(), a);
  general.project(x.data(), b);
  ++counts.compared;
  const int before = counts.failures;
  auto fail = [&](const std::string& msg) {
    if (++counts.failures <= 10) ADD_FAILURE() << what << ": " << msg;
  };
  for (int si = 0; si < kNumSolids; ++si) {
    const Outline &p = a.outlines[si], &q = b.outlines[si];
    if (p.size != q.size) {
      fail("solid " + std::to_string(si) + ": " + std::to_string(p.size) + " vs " +
           std::to_string(q.size) + " vertices");
      continue;
    }
    counts.projected_solids += p.size >= 3;
    for (int i = 0; i < p.size; ++i)
      if ((p.px[i] - q.px[i]).norm() > 1e-9 || p.depth_mm[i] != q.depth_mm[i] ||
          p.cap[i] != q.cap[i]) {
        fail("solid " + std::to_string(si) + " vertex " + std::to_string(i) + " differs");
        break;
      }
    if (std::abs(p.perimeter_px - q.perimeter_px) > 1e-9 * std::max(1.0, q.perimeter_px) ||
        p.x_min != q.x_min || p.x_max != q.x_max || p.y_min != q.y_min || p.y_max != q.y_max)
      fail("solid " + std::to_string(si) + ": perimeter or bounding box differs");
  }
  if (counts.failures > before) return;
  ASSERT_EQ(a.samples.size(), b.samples.size());
  for (size_t k = 0; k < a.samples.size(); ++k) {
    const EdgeSample &s = a.samples[k], &t = b.samples[k];
    if (std::abs(double(s.x_px) - t.x_px) > 1e-9 || std::abs(double(s.y_px) - t.y_px) > 1e-9 ||
        s.nx != t.nx || s.ny != t.ny || s.depth_mm != t.depth_mm || s.visible != t.visible ||
        s.solid != t.solid) {
      fail("edge sample " + std::to_string(k) + " differs");
      break;
    }
  }
  EXPECT_EQ(a.num_visible, b.num_visible) << what;
  ASSERT_EQ(a.silhouette.size(), b.silhouette.size()) << what;
  for (size_t i = 0; i < a.silhouette.size(); ++i) {
    const RowSpan &s = a.silhouette[i], &t = b.silhouette[i];
    if (s.y != t.y || s.x_begin != t.x_begin || s.x_end != t.x_end) {
      fail("silhouette span " + std::to_string(i) + " differs");
      break;
    }
  }
}

struct Scene {
  HandModel model{HandShape::from_hand_length(185)};
  Camera cam{320, 240, 300, 300, 159.5, 119.5};
  ProjectionConfig fast_cfg, general_cfg;
  Scene(int circle_points = 16) {
    fast_cfg.circle_points = general_cfg.circle_points = circle_points;
    general_cfg.general_hull = true;
  }
};

}  // namespace

TEST(FrustumOutline, EqualsGeneralHullOnRandomStatesAndCameraPoses) {
  for (int m : {4, 7, 16, 33, 64}) {
    Scene st(m);
    Projector fast(st.model, st.cam, st.fast_cfg), general(st.model, st.cam, st.general_cfg);
    std::mt19937 rng(1234 + m);
    Counts counts;
    const int n = m == 16 ? 3000 : 500;
    for (int i = 0; i < n; ++i)
      expect_same(fast, general, random_state(rng),
                  "m=" + std::to_string(m) + " state " + std::to_string(i), counts);
    EXPECT_EQ(counts.failures, 0) << "m=" << m;
    EXPECT_GT(counts.projected_solids, 10 * counts.compared);  // most solids in front
  }
}

TEST(FrustumOutline, EqualsGeneralHullEndOnEdgeOnAndNearPlane) {
  Scene st;
  Projector fast(st.model, st.cam, st.fast_cfg), general(st.model, st.cam, st.general_cfg);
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
      expect_same(fast, general, view_solid(st.model, x, si, 0.5, t, d, rng),
                  tag + " end-on tilt " + std::to_string(t), counts);
      expect_same(fast, general, view_solid(st.model, x, si, 0.5, M_PI - t, d, rng),
                  tag + " end-on (distal first) tilt " + std::to_string(t), counts);
      // A cap seen edge-on (its plane through the camera centre).
      expect_same(fast, general, view_solid(st.model, x, si, 0, M_PI / 2 - t, d, rng),
                  tag + " proximal cap edge-on " + std::to_string(t), counts);
      expect_same(fast, general, view_solid(st.model, x, si, 1, M_PI / 2 + t, d, rng),
                  tag + " distal cap edge-on " + std::to_string(t), counts);
    }
    // Solids straddling and just beyond the near plane (10 mm).
    for (double dn : {9.0, 10.0, 10.5, 12.0, 20.0})
      expect_same(fast, general, view_solid(st.model, x, si, 0.5, 0.3, dn, rng),
                  "state " + std::to_string(i) + " near plane " + std::to_string(dn), counts);
  }
  EXPECT_EQ(counts.failures, 0);
  EXPECT_GT(counts.compared, 7000);
}

TEST(FrustumOutline, GeneralHullIsTheDocumentedDefaultOff) {
  EXPECT_FALSE(ProjectionConfig().general_hull);
}
