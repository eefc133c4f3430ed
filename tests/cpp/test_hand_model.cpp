#include <gtest/gtest.h>

#include <cmath>

#include "handtrack/hand_model.hpp"
#include "handtrack/projection.hpp"

using namespace handtrack;

namespace {
std::array<double, kStateDim> rest(double z_mm = 400) {
  std::array<double, kStateDim> x{};
  x[5] = z_mm;
  return x;
}
}  // namespace

TEST(HandModel, StraightMiddleFingerSpansTheHandLength) {
  HandModel model(HandShape::from_hand_length(190));
  HandPose pose;
  auto x = rest();
  model.forward(x.data(), pose);
  EXPECT_NEAR((pose.keypoints[12] - pose.keypoints[0]).norm(), 190.0, 1e-9);
  EXPECT_NEAR(pose.keypoints[12].x(), 0.0, 1e-12);
}

TEST(HandModel, RejectsBadShapesAndStates) {
  EXPECT_THROW(HandShape::from_hand_length(10), std::invalid_argument);
  HandShape s = HandShape::from_hand_length();
  s.radius_mm(3, 1) = -1;
  EXPECT_THROW(HandModel{s}, std::invalid_argument);
  auto x = rest();
  x[9] = std::nan("");
  EXPECT_THROW(HandModel::check_state(x.data()), std::invalid_argument);
}

TEST(Solid, FrustumEntryDepthOfACylinderSeenSideOn) {
  Solid s;
  s.a = {-50, 0, 500};
  s.b = {50, 0, 500};
  s.ra = s.rb = 10;
  EXPECT_NEAR(s.entry_depth({0, 0, 1}), 490.0, 1e-9);    // front of the lateral surface
  EXPECT_TRUE(std::isinf(s.entry_depth({0, 0.1, 1})));   // passes above it
  EXPECT_NEAR(s.entry_depth({-0.1, 0, 1}), 490.0, 0.5);  // still hits, a little off-centre
  Solid cone = s;
  cone.rb = 2;  // narrows towards +x
  EXPECT_GT(cone.entry_depth({0.09, 0, 1}), s.entry_depth({0.09, 0, 1}));
}

TEST(Solid, SlabEntryDepth) {
  Solid s;
  s.kind = Solid::Kind::kSlab;
  const double z0 = 400, z1 = 420;
  s.corners = {Eigen::Vector3d(-40, -40, z0),
               {40, -40, z0},
               {40, 40, z0},
               {-40, 40, z0},
               {-40, -40, z1},
               {40, -40, z1},
               {40, 40, z1},
               {-40, 40, z1}};
  EXPECT_NEAR(s.entry_depth({0, 0, 1}), z0, 1e-9);
  EXPECT_TRUE(std::isinf(s.entry_depth({0.2, 0, 1})));
}

TEST(Projector, SamplesSumToKAndSilhouetteSpansAreSortedDisjoint) {
  HandModel model;
  Camera cam(320, 240, 300, 300, 159.5, 119.5);
  Projector proj(model, cam);
  ProjectedHand ph;
  auto x = rest(450);
  x[1] = M_PI;
  x[4] = -60;
  proj.project(x.data(), ph);
  ASSERT_EQ(int(ph.samples.size()), proj.config().num_samples);
  EXPECT_GT(ph.num_visible, proj.config().num_samples / 2);
  for (size_t i = 1; i < ph.silhouette.size(); ++i) {
    const RowSpan &a = ph.silhouette[i - 1], &b = ph.silhouette[i];
    EXPECT_TRUE(a.y < b.y || (a.y == b.y && a.x_end < b.x_begin));
  }
  // Reusing the workspace gives the same answer.
  auto first = ph.silhouette;
  proj.project(x.data(), ph);
  ASSERT_EQ(first.size(), ph.silhouette.size());
  for (size_t i = 0; i < first.size(); ++i) EXPECT_EQ(first[i].x_end, ph.silhouette[i].x_end);
}
