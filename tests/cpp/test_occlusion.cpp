// Self-occlusion of the edge samples against the rule written out plainly:
// every other solid is tried (no bounding-box or per-sample prefilter), a
// cap edge at a joint is hidden where the solid across the joint covers it
// in the image, and any other sample where a solid that reaches nearer than
// the sample's outline hides it along the viewing ray (Solid::entry_depth,
// the solid's own intersection code, not the projector's hoisted copy).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "handtrack/hand_model.hpp"
#include "handtrack/projection.hpp"
#include "handtrack/state.hpp"
#include "random_states.hpp"

using namespace handtrack;

namespace {

using test_states::State;

// A hand in view, in any orientation, with random in-limit fingers.
State random_state(std::mt19937& rng) {
  State x = test_states::random_global(rng, 250, 450);
  test_states::random_fingers(x, rng);
  return x;
}

// Strictly inside a counter-clockwise convex polygon.
bool strictly_inside(const Outline& o, double x, double y) {
  for (int i = 0; i < o.size; ++i) {
    const Eigen::Vector2d& a = o.px[size_t(i)];
    const Eigen::Vector2d& b = o.px[size_t(i + 1 == o.size ? 0 : i + 1)];
    if (!((b.x() - a.x()) * (y - a.y()) - (b.y() - a.y()) * (x - a.x()) > 0)) return false;
  }
  return true;
}

// Where sample j of n lies on an outline, recomputed as the projector places
// it (at (j + 1/2) perimeter / n from vertex 0, by arc length), in double,
// and the cap of its edge (-1: a lateral edge).
struct OutlinePosition {
  Eigen::Vector2d px;
  double depth_mm;
  int cap;
};

OutlinePosition sample_position(const Outline& o, int j, int n) {
  const double s = (j + 0.5) * (o.perimeter_px / n);
  double start = 0;
  int e = 0;
  while (e < o.size - 1 && s > start + o.edge_px[size_t(e)]) start += o.edge_px[size_t(e++)];
  const int e1 = e + 1 == o.size ? 0 : e + 1;
  const double len = o.edge_px[size_t(e)];
  const double t = len > 0 ? std::clamp((s - start) / len, 0.0, 1.0) : 0.0;
  OutlinePosition p;
  p.px = (1 - t) * o.px[size_t(e)] + t * o.px[size_t(e1)];
  p.depth_mm = (1 - t) * o.depth_mm[size_t(e)] + t * o.depth_mm[size_t(e1)];
  p.cap = o.cap[size_t(e)] == o.cap[size_t(e1)] ? o.cap[size_t(e)] : -1;
  return p;
}

}  // namespace

TEST(Occlusion, EqualsThePlainRuleOverEveryOtherSolid) {
  const HandModel model;
  const Camera camera(320, 240, 300, 300, 159.5, 119.5);
  ProjectionConfig config;
  const Projector projector(model, camera, config);
  const auto& parent = HandModel::solid_parent();
  const double tol = config.occlusion_tolerance_mm;
  std::mt19937 rng(20261218);
  ProjectedHand ws;
  int hidden_at_joint = 0, hidden_by_ray = 0, samples = 0, near_threshold = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const State x = random_state(rng);
    projector.project(x.data(), ws);
    int k = 0;
    for (int si = 0; si < kNumSolids; ++si) {
      const Outline& o = ws.outlines[size_t(si)];
      const int n = projector.samples_per_solid()[size_t(si)];
      const int child = (si != kPalmSolid && (si - 1) % kBonesPerDigit < 2) ? si + 1 : -1;
      for (int j = 0; j < n; ++j, ++k) {
        const EdgeSample& es = ws.samples[size_t(k)];
        ASSERT_EQ(es.solid, si);
        if (o.size < 3 || o.perimeter_px <= 0) {
          EXPECT_FALSE(es.visible);
          continue;
        }
        ++samples;
        const OutlinePosition at = sample_position(o, j, n);
        ASSERT_EQ(es.x_px, float(at.px.x()));
        ASSERT_EQ(es.y_px, float(at.px.y()));
        const double px = at.px.x(), py = at.px.y(), depth = at.depth_mm;
        const int cap = at.cap;
        const Eigen::Vector3d ray((px - camera.cx) / camera.fx, (py - camera.cy) / camera.fy, 1);
        bool joint_hidden = false, ray_hidden = false, tie = false;
        for (int sj = 0; sj < kNumSolids; ++sj) {
          const Outline& q = ws.outlines[size_t(sj)];
          if (sj == si || q.size < 3) continue;
          const bool neighbour = sj == parent[size_t(si)] || parent[size_t(sj)] == si;
          if (!neighbour && q.z_min_mm >= o.z_max_mm - tol) continue;  // never nearer
          if ((cap == 0 && sj == parent[size_t(si)]) || (cap == 1 && sj == child)) {
            joint_hidden = joint_hidden || strictly_inside(q, px, py);
          } else if (q.z_min_mm < depth - tol) {
            const double entry = ws.pose.solids[size_t(sj)].entry_depth(ray);
            ray_hidden = ray_hidden || entry < depth - tol;
            tie = tie || std::abs(entry - (depth - tol)) < 1e-6;
          }
        }
        // entry_depth and the projector's copy round differently: a ray
        // entering within a hair of the threshold may go either way.
        if (tie) {
          ++near_threshold;
          continue;
        }
        EXPECT_EQ(es.visible, !(joint_hidden || ray_hidden))
            << "trial " << trial << " solid " << si << " sample " << j << " cap " << cap;
        hidden_at_joint += joint_hidden;
        hidden_by_ray += ray_hidden && !joint_hidden;
      }
    }
  }
  // Not vacuous: both rules hide many samples.
  EXPECT_GT(hidden_at_joint, samples / 50);
  EXPECT_GT(hidden_by_ray, samples / 50);
  EXPECT_LT(near_threshold, samples / 1000);
}
