// The silhouette on every s-th row (ProjectionConfig::silhouette_row_step)
// and the XOR estimated from those rows: the rows kept are exactly the
// every-row silhouette's rows y % s == 0, reused solids included, and the XOR
// is s times the brute-force count on those rows.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

#include "handtrack/evaluator.hpp"
#include "handtrack/hand_model.hpp"
#include "handtrack/image_cues.hpp"
#include "handtrack/likelihood.hpp"
#include "handtrack/projection.hpp"
#include "random_states.hpp"
#include "test_inputs.hpp"

using namespace handtrack;

namespace {

using test_inputs::camera;
using test_inputs::random_mask;
using test_states::random_fingers;
using test_states::random_global;
using test_states::State;

// The spans of `all` on the rows y % step == 0.
Silhouette every_nth_row(const Silhouette& all, int step) {
  Silhouette out;
  for (const RowSpan& s : all)
    if (s.y % step == 0) out.push_back(s);
  return out;
}

void expect_same_spans(const Silhouette& a, const Silhouette& b, const std::string& tag) {
  ASSERT_EQ(a.size(), b.size()) << tag;
  for (size_t i = 0; i < a.size(); ++i)
    ASSERT_TRUE(a[i].y == b[i].y && a[i].x_begin == b[i].x_begin && a[i].x_end == b[i].x_end)
        << tag << " span " << i;
}

}  // namespace

TEST(SilhouetteRows, EveryNthRowOfTheFullSilhouetteReusedOrNot) {
  const HandModel model;
  ProjectionConfig full_cfg;
  full_cfg.reuse_solids = false;
  const Projector full(model, camera(), full_cfg);
  std::mt19937 rng(23);
  for (int step : {2, 3, 4, 8}) {  // powers of two round up without a division
    ProjectionConfig cfg;
    cfg.silhouette_row_step = step;
    const Projector sparse(model, camera(), cfg);
    ProjectedHand reused, fresh;
    int reuses = 0, nonempty = 0;
    // Groups sharing a global pose, so the palm's rows are recorded and reused.
    for (int g = 0; g < 30; ++g) {
      State base = random_global(rng, 250, 600);
      for (int j = 0; j < 6; ++j) {
        State x = base;
        random_fingers(x, rng);
        sparse.project(x.data(), reused);
        full.project(x.data(), fresh);
        reuses += reused.reused[kPalmSolid];
        nonempty += !reused.silhouette.empty();
        expect_same_spans(reused.silhouette, every_nth_row(fresh.silhouette, step),
                          "step " + std::to_string(step) + " state " + std::to_string(6 * g + j));
      }
    }
    EXPECT_GT(reuses, 30 * 3) << "the palm's rows were not reused";
    EXPECT_GT(nonempty, 150);
  }
}

TEST(SilhouetteRows, XorIsTheStepTimesTheCountOnTheSampledRows) {
  std::mt19937 rng(29);
  for (int trial = 0; trial < 12; ++trial) {
    const int step = 1 + trial % 4;
    const cv::Mat f = random_mask(23, 37, 0.3 + 0.03 * trial, rng);
    const cv::Mat m = random_mask(23, 37, 0.5, rng);
    const Observation obs = Observation::from_maps(cv::Mat::zeros(23, 37, CV_8U), f);
    const Silhouette spans = spans_from_mask(m);  // every row: the others are ignored
    int64_t brute = 0;
    for (int y = 0; y < 23; y += step)
      for (int x = 0; x < 37; ++x)
        brute += (f.at<uint8_t>(y, x) != 0) != (m.at<uint8_t>(y, x) != 0);
    EXPECT_EQ(xor_count(obs, spans.data(), int(spans.size()), step), step * brute)
        << "step " << step;
    const Silhouette sampled = every_nth_row(spans, step);
    EXPECT_EQ(xor_count(obs, sampled.data(), int(sampled.size()), step), step * brute);
  }
  const Observation obs =
      Observation::from_maps(cv::Mat::zeros(4, 5, CV_8U), cv::Mat::ones(4, 5, CV_8U));
  EXPECT_THROW(xor_count(obs, nullptr, 0, 0), std::invalid_argument);
  EXPECT_THROW(xor_count(obs, nullptr, 0, kMaxSilhouetteRowStep + 1), std::invalid_argument);
  ProjectionConfig bad;
  bad.silhouette_row_step = 0;
  EXPECT_THROW(Projector(HandModel(), camera(), bad), std::invalid_argument);
}

TEST(SilhouetteRows, EvaluatorEstimatesTheXorFromTheSampledRows) {
  const HandModel model;
  std::mt19937 rng(31);
  cv::Mat fg = random_mask(240, 320, 0.2, rng);
  fg(cv::Rect(110, 50, 100, 140)).setTo(1);
  const Observation obs = Observation::from_maps(random_mask(240, 320, 0.05, rng), fg);
  ProjectionConfig cfg2;
  cfg2.silhouette_row_step = 2;
  const Projector every(model, camera()), second(model, camera(), cfg2);
  const LikelihoodConfig lc;
  const HandEvaluator e1(every, lc), e2(second, lc);
  ProjectedHand w1, w2, mask_ws;
  for (int i = 0; i < 50; ++i) {
    State x = random_global(rng, 300, 500);
    random_fingers(x, rng);
    const LikelihoodParts p1 = e1.evaluate(obs, x.data(), w1);
    const LikelihoodParts p2 = e2.evaluate(obs, x.data(), w2);
    // The edge term does not depend on the silhouette's rows.
    ASSERT_EQ(p1.edge_log, p2.edge_log) << "state " << i;
    // The XOR: twice the count on the even rows of the full silhouette's mask.
    every.project(x.data(), mask_ws);
    cv::Mat m(240, 320, CV_8U);
    Projector::rasterise(mask_ws.silhouette, m.data, 0, 0, 320, 240, int(m.step));
    int64_t even = 0, area = 0;
    for (int y = 0; y < 240; y += 2)
      for (int xx = 0; xx < 320; ++xx) {
        even += (fg.at<uint8_t>(y, xx) != 0) != (m.at<uint8_t>(y, xx) != 0);
        area += m.at<uint8_t>(y, xx) != 0;
      }
    ASSERT_EQ(p2.xor_px, 2 * even) << "state " << i;
    ASSERT_EQ(p2.model_area_px, 2 * area) << "state " << i;
    ASSERT_EQ(p1.xor_px, xor_count(obs, mask_ws.silhouette.data(), int(mask_ws.silhouette.size())));
  }
}
