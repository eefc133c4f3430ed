// Reusing solids between evaluations that leave them where they were
// (SolidCache, EdgeSumMemo: the palm while the global pose is held, the held
// digits of the output polish) changes no result: projections and
// likelihoods computed on a reused workspace equal those computed from
// scratch, bit for bit, whatever the order of states, observations and
// likelihood models.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <opencv2/core.hpp>
#include <random>
#include <string>

#include "handtrack/evaluator.hpp"
#include "handtrack/hand_model.hpp"
#include "handtrack/image_cues.hpp"
#include "handtrack/projection.hpp"
#include "handtrack/state.hpp"
#include "random_states.hpp"
#include "test_inputs.hpp"

using namespace handtrack;

namespace {

using test_inputs::camera;
using test_states::random_fingers;
using test_states::random_global;
using test_states::State;

// Finger searches: groups of states that share a global pose, with now and
// then a state of another pose in between (a miss that must not leave the
// cache believing the old palm is current).
std::vector<State> search_like_states(std::mt19937& rng, int groups, int per_group) {
  std::vector<State> out;
  for (int gi = 0; gi < groups; ++gi) {
    State g = random_global(rng);
    for (int j = 0; j < per_group; ++j) {
      State x = g;
      if (j == per_group / 2) x = random_global(rng);
      random_fingers(x, rng);
      out.push_back(x);
    }
  }
  return out;
}

// The output polish's digit blocks: groups that hold the global pose and
// four digits and move the fifth (a different one each group), with now and
// then a state that moves everything in between.
std::vector<State> digit_block_states(std::mt19937& rng, int groups, int per_group) {
  std::vector<State> out;
  for (int gi = 0; gi < groups; ++gi) {
    State base = random_global(rng);
    random_fingers(base, rng);
    const int digit = gi % kNumDigits;
    for (int j = 0; j < per_group; ++j) {
      State x = base;
      if (j == per_group / 2) {
        x = random_global(rng);
        random_fingers(x, rng);
      } else {
        for (int i = 0; i < kDofsPerDigit; ++i) {
          const int dof = kFingerOffset + kDofsPerDigit * digit + i;
          x[size_t(dof)] =
              std::uniform_real_distribution<double>(dof_lower()[dof], dof_upper()[dof])(rng);
        }
      }
      out.push_back(x);
    }
  }
  return out;
}

void expect_same_projection(const ProjectedHand& a, const ProjectedHand& b,
                            const std::string& tag) {
  for (int si = 0; si < kNumSolids; ++si) {
    const Outline &p = a.outlines[size_t(si)], &q = b.outlines[size_t(si)];
    ASSERT_EQ(p.size, q.size) << tag << " solid " << si;
    for (int i = 0; i < p.size; ++i) {
      ASSERT_EQ(p.px[size_t(i)], q.px[size_t(i)]) << tag << " solid " << si << " vertex " << i;
      ASSERT_EQ(p.depth_mm[size_t(i)], q.depth_mm[size_t(i)]) << tag;
      ASSERT_EQ(p.cap[size_t(i)], q.cap[size_t(i)]) << tag;
    }
    ASSERT_EQ(p.z_min_mm, q.z_min_mm) << tag;
  }
  ASSERT_EQ(a.samples.size(), b.samples.size()) << tag;
  for (size_t k = 0; k < a.samples.size(); ++k) {
    const EdgeSample &s = a.samples[k], &t = b.samples[k];
    ASSERT_TRUE(s.x_px == t.x_px && s.y_px == t.y_px && s.nx == t.nx && s.ny == t.ny &&
                s.depth_mm == t.depth_mm && s.solid == t.solid && s.visible == t.visible)
        << tag << " sample " << k;
  }
  ASSERT_EQ(a.num_visible, b.num_visible) << tag;
  ASSERT_EQ(a.silhouette.size(), b.silhouette.size()) << tag;
  for (size_t i = 0; i < a.silhouette.size(); ++i) {
    const RowSpan &s = a.silhouette[i], &t = b.silhouette[i];
    ASSERT_TRUE(s.y == t.y && s.x_begin == t.x_begin && s.x_end == t.x_end) << tag << " span " << i;
  }
}

Observation random_observation(unsigned seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution edge(0.08), fg(0.3);
  std::uniform_real_distribution<float> angle(-3.14159f, 3.14159f);
  cv::Mat e(240, 320, CV_8U), f(240, 320, CV_8U), o(240, 320, CV_32F);
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x) {
      e.at<uint8_t>(y, x) = edge(rng);
      f.at<uint8_t>(y, x) = fg(rng) || (x > 100 && x < 220 && y > 60 && y < 180);
      o.at<float>(y, x) = angle(rng);
    }
  return Observation::from_maps(e, f, o);
}

// Evaluates `states` on a reusing and on a from-scratch workspace and
// requires the same likelihood parts, bit for bit. Two models and two
// observations share the workspaces, in turn: mostly the first pair, as a
// search, and at one state in `one_in` another pair, so remembered edge
// sums must belong to one (observation, model) pair only.
void expect_same_likelihoods(const std::vector<State>& states, const LikelihoodConfig& gated,
                             const LikelihoodConfig& plain, const Observation (&obs)[2],
                             std::mt19937& rng, int one_in) {
  const HandModel model;
  ProjectionConfig on_cfg, off_cfg;
  off_cfg.reuse_solids = false;
  const Projector on(model, camera(), on_cfg), off(model, camera(), off_cfg);
  const HandEvaluator on_gated(on, gated), on_plain(on, plain);
  const HandEvaluator off_gated(off, gated), off_plain(off, plain);
  ProjectedHand reused, fresh;
  std::uniform_int_distribution<int> coin(0, one_in - 1);
  for (size_t i = 0; i < states.size(); ++i) {
    const int pick = coin(rng) == 0 ? int(i % 4) : 0;
    const Observation& o = obs[pick % 2];
    const bool g = pick < 2;
    const LikelihoodParts p = (g ? on_gated : on_plain).evaluate(o, states[i].data(), reused);
    const LikelihoodParts q = (g ? off_gated : off_plain).evaluate(o, states[i].data(), fresh);
    ASSERT_EQ(p.log_likelihood, q.log_likelihood) << "state " << i;
    ASSERT_EQ(p.edge_log, q.edge_log) << "state " << i;
    ASSERT_EQ(p.xor_px, q.xor_px) << "state " << i;
    ASSERT_EQ(p.visible_samples, q.visible_samples) << "state " << i;
  }
}

}  // namespace

TEST(PalmReuse, ProjectionEqualsProjectionFromScratch) {
  const HandModel model;
  ProjectionConfig on_cfg, off_cfg;
  off_cfg.reuse_solids = false;
  const Projector on(model, camera(), on_cfg), off(model, camera(), off_cfg);
  std::mt19937 rng(7);
  const std::vector<State> states = search_like_states(rng, 60, 12);
  ProjectedHand reused;
  int hits = 0;
  for (size_t i = 0; i < states.size(); ++i) {
    on.project(states[i].data(), reused);
    hits += reused.reused[kPalmSolid];
    ProjectedHand fresh;
    off.project(states[i].data(), fresh);
    EXPECT_FALSE(fresh.any_reused());
    expect_same_projection(reused, fresh, "state " + std::to_string(i));
  }
  // Each group of 12: the palm is recorded at the second state in a row that
  // holds it and reused from the third; the odd one out and the one after it
  // start over. So 2 + 1 + 2 of 12 are not reused.
  EXPECT_EQ(hits, 60 * (12 - 5));
}

TEST(PalmReuse, AnotherProjectorDoesNotReuseThePalm) {
  const HandModel model;
  ProjectionConfig fine, coarse;
  coarse.num_samples = 120;
  coarse.circle_points = 8;
  const Projector a(model, camera(), fine), b(model, camera(), coarse);
  std::mt19937 rng(3);
  State x = random_global(rng);
  random_fingers(x, rng);
  ProjectedHand ws, fresh;
  a.project(x.data(), ws);
  b.project(x.data(), ws);  // same palm, other projector
  EXPECT_FALSE(ws.any_reused());
  b.project(x.data(), fresh);
  expect_same_projection(ws, fresh, "other projector");
}

TEST(PalmReuse, LikelihoodEqualsLikelihoodFromScratch) {
  LikelihoodConfig gated, plain;
  plain.orientation_gating = false;
  plain.edge_inset_px = 0.5;
  const Observation obs[2] = {random_observation(1), random_observation(2)};
  std::mt19937 rng(11);
  const std::vector<State> states = search_like_states(rng, 40, 10);
  ASSERT_EQ(states.size(), 400u);
  expect_same_likelihoods(states, gated, plain, obs, rng, 4);
}

TEST(SolidReuse, HeldDigitsAreReusedAndProjectAsFromScratch) {
  const HandModel model;
  ProjectionConfig on_cfg, off_cfg;
  off_cfg.reuse_solids = false;
  const Projector on(model, camera(), on_cfg), off(model, camera(), off_cfg);
  std::mt19937 rng(17);
  const std::vector<State> states = digit_block_states(rng, 25, 10);
  ProjectedHand reused;
  int palm_hits = 0, finger_hits = 0, moved_digit_hits = 0;
  for (size_t i = 0; i < states.size(); ++i) {
    on.project(states[i].data(), reused);
    const int digit = int(i / 10) % kNumDigits;
    palm_hits += reused.reused[kPalmSolid];
    for (int d = 0; d < kNumDigits; ++d)
      for (int b = 0; b < kBonesPerDigit; ++b)
        (d == digit ? moved_digit_hits : finger_hits) += reused.reused[size_t(phalanx_solid(d, b))];
    ProjectedHand fresh;
    off.project(states[i].data(), fresh);
    expect_same_projection(reused, fresh, "state " + std::to_string(i));
  }
  // Per group of 10 (as the palm test): recorded at the second state, reused
  // from the third, the odd one out and the one after it start over: 5 of 10.
  EXPECT_EQ(palm_hits, 25 * 5);
  EXPECT_EQ(finger_hits, 25 * 5 * (kNumDigits - 1) * kBonesPerDigit);
  EXPECT_EQ(moved_digit_hits, 0);
}

TEST(SolidReuse, LikelihoodOfDigitBlocksEqualsLikelihoodFromScratch) {
  LikelihoodConfig gated, plain;
  plain.orientation_gating = false;
  const Observation obs[2] = {random_observation(3), random_observation(4)};
  std::mt19937 rng(19);
  const std::vector<State> states = digit_block_states(rng, 30, 12);
  ASSERT_EQ(states.size(), 360u);
  expect_same_likelihoods(states, gated, plain, obs, rng, 6);
}
