// The per-frame edge table: its cells against the edge term written out, and
// the observation's cache of tables.
#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <opencv2/core.hpp>
#include <random>
#include <stdexcept>
#include <thread>
#include <vector>

#include "handtrack/edge_table.hpp"
#include "handtrack/image_cues.hpp"
#include "handtrack/likelihood.hpp"
#include "test_inputs.hpp"

using namespace handtrack;
using test_inputs::direct_log_pk;
using test_inputs::random_mask;

namespace {

struct Scene {
  cv::Mat edges, theta;
  Observation obs;
};

Scene scene(std::mt19937& rng) {
  Scene s;
  s.edges = random_mask(30, 41, 0.12, rng);
  s.theta = cv::Mat(30, 41, CV_32F);
  cv::randu(s.theta, -M_PI, M_PI);
  s.obs = Observation::from_maps(s.edges, cv::Mat::zeros(30, 41, CV_8U), s.theta, 16);
  return s;
}

LikelihoodConfig config(int directions, bool gate) {
  LikelihoodConfig c;
  c.search_px = 7;
  c.sigma_e_px = 1.7;
  c.orientation_gating = gate;
  c.orientation_tolerance_rad = 0.6;
  c.edge_table_directions = directions;
  return c;
}

}  // namespace

TEST(EdgeTable, EveryCellIsTheSearchFromItsPixelCentre) {
  std::mt19937 rng(5);
  for (const bool gate : {false, true}) {
    const Scene s = scene(rng);
    const LikelihoodConfig c = config(12, gate);
    const EdgeTable table(s.obs, LikelihoodModel(c));
    double total = 0;
    for (int d = 0; d < c.edge_table_directions; ++d) {
      EdgeSample e;
      e.nx = float(std::cos(d * M_PI / c.edge_table_directions));
      e.ny = float(std::sin(d * M_PI / c.edge_table_directions));
      for (int y = -9; y < 30 + 9; ++y)
        for (int x = -9; x < 41 + 9; ++x) {
          e.x_px = float(x);
          e.y_px = float(y);
          const double expected = std::expm1(direct_log_pk(s.edges, s.theta, e, c));
          ASSERT_NEAR(table.at(d, x, y), expected, 1e-6 * std::max(1.0, expected))
              << "d " << d << " at (" << x << ", " << y << ") gate " << gate;
          total += expected;
        }
    }
    EXPECT_GT(total, 1000.0);  // not vacuous
  }
}

TEST(EdgeTable, ModelsThatAgreeOnTheEdgeTermShareTheObservationsTable) {
  std::mt19937 rng(6);
  const Scene s = scene(rng);
  LikelihoodConfig a = config(16, true), b = a, other = a;
  b.edge_inset_px = 0.5;  // applied at lookup: the same cells
  b.sigma_s = 0.01;       // the silhouette term: the same cells
  other.search_px = 5;
  const auto ta = edge_table(s.obs, LikelihoodModel(a));
  EXPECT_EQ(edge_table(s.obs, LikelihoodModel(b)), ta);
  EXPECT_NE(edge_table(s.obs, LikelihoodModel(other)), ta);
  // Copies of the observation share the cache; threads asking at once get one table.
  const Observation copy = s.obs;
  std::vector<std::shared_ptr<const EdgeTable>> got(4);
  std::vector<std::thread> threads;
  LikelihoodConfig fresh = a;
  fresh.sigma_e_px = 2.5;
  for (size_t i = 0; i < got.size(); ++i)
    threads.emplace_back([&, i] { got[i] = edge_table(copy, LikelihoodModel(fresh)); });
  for (auto& t : threads) t.join();
  for (const auto& t : got) EXPECT_EQ(t, got[0]);
  EXPECT_EQ(edge_table(s.obs, LikelihoodModel(fresh)), got[0]);
}

TEST(EdgeTable, AnObservationWithAnotherForegroundKeepsTheTables) {
  std::mt19937 rng(8);
  const Scene s = scene(rng);
  const LikelihoodModel model(config(16, true));
  const auto table = edge_table(s.obs, model);
  const cv::Mat fg = random_mask(30, 41, 0.3, rng);
  const Observation band = s.obs.with_foreground(fg);
  EXPECT_EQ(edge_table(band, model), table);  // shared, not rebuilt
  EXPECT_NE(band.id, s.obs.id);               // the foreground's caches (EdgeSumMemo) start afresh
  EXPECT_EQ(band.edges_id, s.obs.edges_id);   // the edges' (EdgeTable) carry over
  EXPECT_EQ(band.foreground_count, cv::countNonZero(fg));
  EXPECT_EQ(cv::norm(band.edges(), s.obs.edges(), cv::NORM_INF), 0.0);
  // The same foreground state as an observation built from the maps.
  const Observation fresh = Observation::from_maps(s.edges, fg, s.theta, 16);
  EXPECT_EQ(band.row_prefix, fresh.row_prefix);
  EXPECT_THROW(s.obs.with_foreground(cv::Mat::zeros(30, 40, CV_8U)), std::invalid_argument);
}

TEST(EdgeTable, RefusesANarrowPadding) {
  std::mt19937 rng(7);
  const cv::Mat edges = random_mask(10, 12, 0.2, rng);
  const Observation obs = Observation::from_maps(edges, cv::Mat::zeros(10, 12, CV_8U), {}, 7);
  EXPECT_THROW(EdgeTable(obs, LikelihoodModel(config(8, false))), std::invalid_argument);
  EXPECT_THROW(EdgeTable(obs, LikelihoodModel(config(0, false))), std::invalid_argument);
  LikelihoodConfig c = config(8, false);
  c.search_px = 6;
  EXPECT_NO_THROW(EdgeTable(obs, LikelihoodModel(c)));
}
