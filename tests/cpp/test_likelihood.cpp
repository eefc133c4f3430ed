// The Sec. 5 likelihood kernels against direct, independent loops.
#include <gtest/gtest.h>

#include <cmath>
#include <opencv2/core.hpp>
#include <random>
#include <stdexcept>
#include <vector>

#include "handtrack/image_cues.hpp"
#include "handtrack/likelihood.hpp"
#include "test_inputs.hpp"

using namespace handtrack;

namespace {

using test_inputs::direct_log_pk;
using test_inputs::random_mask;

EdgeSamples random_samples(int count, int cols, int rows, double margin, std::mt19937& rng) {
  std::uniform_real_distribution<double> ux(-margin, cols + margin), uy(-margin, rows + margin),
      ua(0, 2 * M_PI);
  std::bernoulli_distribution hidden(0.1);
  EdgeSamples out(static_cast<size_t>(count));
  for (auto& s : out) {
    const double a = ua(rng);
    s.x_px = float(ux(rng));
    s.y_px = float(uy(rng));
    s.nx = float(std::cos(a));
    s.ny = float(std::sin(a));
    s.visible = !hidden(rng);
  }
  return out;
}

}  // namespace

TEST(Likelihood, XorCountEqualsBruteForceOnRandomMasks) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const cv::Mat f = random_mask(23, 37, 0.3 + 0.02 * trial, rng);
    const cv::Mat m = random_mask(23, 37, 0.5, rng);
    const Observation obs = Observation::from_maps(cv::Mat::zeros(23, 37, CV_8U), f);
    const Silhouette spans = spans_from_mask(m);
    validate_silhouette(spans.data(), int(spans.size()), 37, 23);
    int64_t brute = 0, area = 0;
    for (int y = 0; y < 23; ++y)
      for (int x = 0; x < 37; ++x) {
        brute += (f.at<uint8_t>(y, x) != 0) != (m.at<uint8_t>(y, x) != 0);
        area += m.at<uint8_t>(y, x) != 0;
      }
    EXPECT_EQ(xor_count(obs, spans.data(), int(spans.size())), brute);
    EXPECT_EQ(silhouette_area(spans.data(), int(spans.size())), area);
  }
}

TEST(Likelihood, XorClipsSpansOutsideTheImage) {
  cv::Mat f = cv::Mat::zeros(4, 5, CV_8U);
  f.row(1).setTo(1);  // |F| = 5
  const Observation obs = Observation::from_maps(cv::Mat::zeros(4, 5, CV_8U), f);
  const RowSpan spans[] = {{-1, 0, 5}, {1, -3, 2}, {1, 4, 9}, {7, 0, 5}};
  // Inside: row 1, x in [0, 2) and [4, 5): 3 pixels, all foreground.
  EXPECT_EQ(xor_count(obs, spans, 4), 5 + 3 - 2 * 3);
  EXPECT_EQ(xor_count(obs, nullptr, 0), 5);
}

TEST(Likelihood, EdgeTermEqualsDirectLoop) {
  std::mt19937 rng(11);
  for (const bool gate : {false, true})
    for (const int pad : {0, 3, 32}) {
      const cv::Mat edges = random_mask(40, 50, 0.15, rng);
      cv::Mat theta(40, 50, CV_32F);
      cv::randu(theta, -M_PI, M_PI);
      const Observation obs =
          Observation::from_maps(edges, cv::Mat::zeros(40, 50, CV_8U), theta, pad);
      LikelihoodConfig c;
      c.search_px = 7;
      c.sigma_e_px = 1.7;
      c.orientation_gating = gate;
      c.orientation_tolerance_rad = 0.6;
      const LikelihoodModel model(c);
      const EdgeSamples samples = random_samples(300, 50, 40, 12.0, rng);
      std::vector<double> terms(samples.size());
      edge_log_terms(obs, samples.data(), int(samples.size()), model, terms.data());
      double expected = 0.0;
      for (size_t i = 0; i < samples.size(); ++i) {
        const double d = direct_log_pk(edges, theta, samples[i], c);
        EXPECT_NEAR(terms[i], d, 1e-12 * std::max(1.0, d)) << "sample " << i << " pad " << pad;
        expected += d;
      }
      const double total = edge_log_likelihood(obs, samples.data(), int(samples.size()), model);
      EXPECT_NEAR(total, expected, 1e-12 * expected);
      EXPECT_GT(expected, 10.0);  // the case is not vacuous
    }
}

TEST(Likelihood, NoEdgesGivesLogOnePerSample) {
  const Observation obs =
      Observation::from_maps(cv::Mat::zeros(30, 30, CV_8U), cv::Mat::zeros(30, 30, CV_8U));
  std::mt19937 rng(3);
  const EdgeSamples samples = random_samples(50, 30, 30, 5.0, rng);
  const LikelihoodModel model{LikelihoodConfig()};
  EXPECT_EQ(edge_log_likelihood(obs, samples.data(), 50, model), 0.0);
}

TEST(Likelihood, SingleEdgeAlongTheNormal) {
  cv::Mat edges = cv::Mat::zeros(20, 20, CV_8U);
  edges.at<uint8_t>(10, 13) = 1;  // 3 px to the right of (10, 10)
  const Observation obs = Observation::from_maps(edges, cv::Mat::zeros(20, 20, CV_8U));
  LikelihoodConfig c;
  const LikelihoodModel model(c);
  EdgeSample s;
  s.x_px = 10.2f;
  s.y_px = 10.1f;
  s.nx = -1.0f;  // the search is two-sided: the edge is at step s = -3
  s.ny = 0.0f;
  const double scale = 1.0 / (std::sqrt(2 * M_PI) * c.sigma_e_px * c.q * c.lambda_per_px);
  const double expected =
      std::log(1.0 + scale * std::exp(-9.0 / (2 * c.sigma_e_px * c.sigma_e_px)));
  EXPECT_NEAR(edge_log_likelihood(obs, &s, 1, model), expected, 1e-14);
  s.visible = false;
  EXPECT_EQ(edge_log_likelihood(obs, &s, 1, model), 0.0);
  s.visible = true;
  s.x_px = std::nanf("");
  EXPECT_EQ(edge_log_likelihood(obs, &s, 1, model), 0.0);  // non-finite: no edge found
  c.search_px = 2;                                         // out of reach
  s.x_px = 10.2f;
  EXPECT_EQ(edge_log_likelihood(obs, &s, 1, LikelihoodModel(c)), 0.0);
}

TEST(Likelihood, OrientationGatingIsSignInsensitive) {
  cv::Mat edges = cv::Mat::zeros(20, 20, CV_8U), theta = cv::Mat::zeros(20, 20, CV_32F);
  edges.at<uint8_t>(10, 12) = 1;
  EdgeSample s;
  s.x_px = 10;
  s.y_px = 10;
  s.nx = 1;
  s.ny = 0;
  LikelihoodConfig c;
  c.orientation_gating = true;
  c.orientation_tolerance_rad = 0.3;
  const LikelihoodModel model(c);
  for (const float t : {0.0f, float(M_PI), 0.25f, float(M_PI) - 0.25f}) {
    theta.at<float>(10, 12) = t;
    const Observation obs = Observation::from_maps(edges, cv::Mat::zeros(20, 20, CV_8U), theta);
    EXPECT_GT(edge_log_likelihood(obs, &s, 1, model), 0.0) << t;
  }
  for (const float t : {float(M_PI / 2), 0.35f, -1.2f}) {
    theta.at<float>(10, 12) = t;
    const Observation obs = Observation::from_maps(edges, cv::Mat::zeros(20, 20, CV_8U), theta);
    EXPECT_EQ(edge_log_likelihood(obs, &s, 1, model), 0.0) << t;
  }
}

TEST(Likelihood, LogLikelihoodCombinesBothTerms) {
  std::mt19937 rng(5);
  const cv::Mat edges = random_mask(60, 80, 0.1, rng);
  const cv::Mat f = random_mask(60, 80, 0.4, rng), m = random_mask(60, 80, 0.4, rng);
  const Observation obs = Observation::from_maps(edges, f);
  const EdgeSamples samples = random_samples(100, 80, 60, 0.0, rng);
  const Silhouette spans = spans_from_mask(m);
  LikelihoodConfig c;
  c.edge_weight = 0.7;
  c.silhouette_weight = 1.3;
  const LikelihoodModel model(c);
  const LikelihoodParts parts =
      likelihood_parts(obs, samples.data(), 100, spans.data(), int(spans.size()), model);
  const double edge = edge_log_likelihood(obs, samples.data(), 100, model);
  const int64_t xr = xor_count(obs, spans.data(), int(spans.size()));
  const double a = double(xr) / double(obs.foreground_count) / c.sigma_s;
  EXPECT_EQ(parts.xor_px, xr);
  EXPECT_DOUBLE_EQ(parts.edge_log, edge);
  EXPECT_DOUBLE_EQ(parts.silhouette_log, -0.5 * a * a);
  EXPECT_DOUBLE_EQ(parts.log_likelihood, 0.7 * edge - 1.3 * 0.5 * a * a);
  EXPECT_DOUBLE_EQ(objective(obs, samples.data(), 100, spans.data(), int(spans.size()), model),
                   -parts.log_likelihood);
  int visible = 0;
  for (const auto& s : samples) visible += s.visible;
  EXPECT_EQ(parts.visible_samples, visible);

  c.silhouette_relative = false;
  c.sigma_s = 500.0;
  const double r = double(xr) / 500.0;
  EXPECT_DOUBLE_EQ(
      silhouette_log_likelihood(obs, spans.data(), int(spans.size()), LikelihoodModel(c)),
      -0.5 * r * r);

  // The linear form, and the XOR's two halves weighed apart: |M \ F| + w |F \ M|,
  // the halves counted from the masks.
  const int64_t on_background = cv::countNonZero((m != 0) & (f == 0));
  const int64_t uncovered = cv::countNonZero((f != 0) & (m == 0));
  ASSERT_EQ(on_background + uncovered, xr);
  c.silhouette_linear = true;
  c.silhouette_uncovered_weight = 0.3;
  EXPECT_DOUBLE_EQ(
      silhouette_log_likelihood(obs, spans.data(), int(spans.size()), LikelihoodModel(c)),
      -(double(on_background) + 0.3 * double(uncovered)) / 500.0);
}

TEST(Likelihood, ManySamplesDoNotOverflow) {
  // Every sample sits on an edge line: p_k ≈ 1 + C Σ_s w_s, product of 5000
  // of them is far beyond double range; the sum of logs is not.
  cv::Mat edges = cv::Mat::ones(50, 50, CV_8U);
  const Observation obs = Observation::from_maps(edges, cv::Mat::zeros(50, 50, CV_8U));
  LikelihoodConfig c;
  c.q = 1e-4;
  c.lambda_per_px = 1e-4;
  const LikelihoodModel model(c);
  EdgeSamples samples(5000);
  for (auto& s : samples) {
    s.x_px = 25;
    s.y_px = 25;
    s.nx = 1;
  }
  double one = 0.0;
  edge_log_terms(obs, samples.data(), 1, model, &one);
  EXPECT_NEAR(edge_log_likelihood(obs, samples.data(), 5000, model), 5000 * one,
              1e-10 * 5000 * one);
}

TEST(Likelihood, InvalidConfigAndSilhouetteThrow) {
  LikelihoodConfig c;
  c.sigma_e_px = 0;
  EXPECT_THROW(LikelihoodModel{c}, std::invalid_argument);
  c = LikelihoodConfig();
  c.search_px = kMaxSearchPx + 1;
  EXPECT_THROW(LikelihoodModel{c}, std::invalid_argument);
  c = LikelihoodConfig();
  c.q = std::nan("");
  EXPECT_THROW(validate(c), std::invalid_argument);
  const RowSpan unsorted[] = {{2, 0, 3}, {1, 0, 3}};
  EXPECT_THROW(validate_silhouette(unsorted, 2, 10, 10), std::invalid_argument);
  const RowSpan overlap[] = {{1, 0, 3}, {1, 2, 5}};
  EXPECT_THROW(validate_silhouette(overlap, 2, 10, 10), std::invalid_argument);
  const RowSpan outside[] = {{1, 0, 11}};
  EXPECT_THROW(validate_silhouette(outside, 1, 10, 10), std::invalid_argument);
}
