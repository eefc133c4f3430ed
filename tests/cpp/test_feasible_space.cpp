// FeasibleSpace against brute-force nearest neighbours, batched = single,
// save/load round trips, and argument checks.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "handtrack/feasible_space.hpp"

namespace handtrack {
namespace {

RowMatrixXd random_samples(int n, int d, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> g(0.0, 0.5);
  RowMatrixXd s(n, d);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < d; ++j) s(i, j) = g(rng);
  return s;
}

// Indices of all samples sorted by distance to q (brute force).
std::vector<std::ptrdiff_t> brute_order(const RowMatrixXd& s, const double* q) {
  std::vector<std::pair<double, std::ptrdiff_t>> d;
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    double acc = 0.0;
    for (Eigen::Index j = 0; j < s.cols(); ++j) acc += (s(i, j) - q[j]) * (s(i, j) - q[j]);
    d.emplace_back(acc, i);
  }
  std::sort(d.begin(), d.end());
  std::vector<std::ptrdiff_t> out;
  for (const auto& p : d) out.push_back(p.second);
  return out;
}

std::string temp_path(const std::string& name) {
  return testing::TempDir() + "/handtrack_" + name + "_" +
         std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + ".bin";
}

TEST(FeasibleSpace, SingleTreeIsExactAgainstBruteForce) {
  const RowMatrixXd s = random_samples(3000, 20, 1);
  const RowMatrixXd q = random_samples(200, 20, 2);
  FeasibleSpace fs(s);
  EXPECT_EQ(fs.size(), 3000);
  EXPECT_EQ(fs.dim(), 20);
  for (Eigen::Index i = 0; i < q.rows(); ++i) {
    const auto order = brute_order(s, q.row(i).data());
    double d2 = -1.0;
    EXPECT_EQ(fs.nearest(q.row(i).data(), &d2), order[0]);
    EXPECT_NEAR(d2, (s.row(order[0]) - q.row(i)).squaredNorm(), 1e-12);
    std::ptrdiff_t idx[5];
    double dd[5];
    fs.knn(q.row(i).data(), 5, idx, dd);
    for (int k = 0; k < 5; ++k) EXPECT_EQ(idx[k], order[size_t(k)]) << "query " << i << " k " << k;
    for (int k = 1; k < 5; ++k) EXPECT_LE(dd[k - 1], dd[k]);
  }
}

TEST(FeasibleSpace, SampleQueryReturnsItself) {
  const RowMatrixXd s = random_samples(500, 20, 3);
  FeasibleSpace fs(s);
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    double d2 = -1.0;
    ASSERT_EQ(fs.nearest(s.row(i).data(), &d2), i);
    EXPECT_EQ(d2, 0.0);
    EXPECT_EQ(fs.sample(i)[7], s(i, 7));
  }
}

TEST(FeasibleSpace, RandomizedTreesRecallGrowsWithChecks) {
  const RowMatrixXd s = random_samples(5000, 20, 4);
  const RowMatrixXd q = random_samples(300, 20, 5);
  FeasibleSpace exact(s);
  FeasibleSpace few(s, FeasibleIndexParams::randomized(4, 16));
  FeasibleSpace many(s, FeasibleIndexParams::randomized(4, 5000));  // checks = N: exhaustive
  int hit_few = 0, hit_many = 0;
  for (Eigen::Index i = 0; i < q.rows(); ++i) {
    const auto truth = exact.nearest(q.row(i).data());
    hit_few += few.nearest(q.row(i).data()) == truth;
    hit_many += many.nearest(q.row(i).data()) == truth;
  }
  EXPECT_EQ(hit_many, q.rows());
  EXPECT_LT(hit_few, hit_many);  // a 16-leaf budget is approximate on 20-D Gaussian data
}

TEST(FeasibleSpace, BatchEqualsSingleForAnyThreadCount) {
  const RowMatrixXd s = random_samples(2000, 20, 6);
  const RowMatrixXd q = random_samples(257, 20, 7);
  for (const auto& p :
       {FeasibleIndexParams::single_exact(), FeasibleIndexParams::randomized(4, 64)}) {
    FeasibleSpace fs(s, p);
    for (int threads : {1, 2, 3}) {
      RowMatrixXi idx(q.rows(), 3);
      RowMatrixXd d2(q.rows(), 3);
      fs.knn_batch(q, 3, idx, d2, threads);
      for (Eigen::Index i = 0; i < q.rows(); ++i) {
        std::ptrdiff_t one[3];
        double dd[3];
        fs.knn(q.row(i).data(), 3, one, dd);
        for (int k = 0; k < 3; ++k) {
          ASSERT_EQ(idx(i, k), one[k]);
          ASSERT_EQ(d2(i, k), dd[k]);
        }
      }
    }
  }
}

// The k nearest by float32 distances summed in column order, ties to the lower
// index, as a sorted index list: a plain sort of (distance, index) pairs.
std::vector<int> brute_set(const RowMatrixXd& s, const double* q, int k) {
  std::vector<std::pair<float, int>> d;
  for (Eigen::Index i = 0; i < s.rows(); ++i) {
    float acc = 0.0f;
    for (Eigen::Index j = 0; j < s.cols(); ++j) {
      const float e = float(s(i, j)) - float(q[j]);
      acc += e * e;
    }
    d.emplace_back(acc, int(i));
  }
  std::sort(d.begin(), d.end());
  std::vector<int> out;
  for (int j = 0; j < k; ++j) out.push_back(d[size_t(j)].second);
  std::sort(out.begin(), out.end());
  return out;
}

void expect_nearest_sets(const RowMatrixXd& s, const RowMatrixXd& q, int k) {
  FeasibleSpace fs(s);
  for (int threads : {1, 2, 3}) {
    RowMatrixXi idx(q.rows(), k);
    fs.nearest_set_batch(q, k, idx, threads);
    for (Eigen::Index i = 0; i < q.rows(); ++i) {
      const auto want = brute_set(s, q.row(i).data(), k);
      for (int j = 0; j < k; ++j)
        ASSERT_EQ(idx(i, j), want[size_t(j)]) << "query " << i << " slot " << j << " k " << k;
    }
  }
}

TEST(FeasibleSpace, NearestSetIsTheFloatBruteForceSet) {
  // 7 queries: groups of four and a remainder; small and large k.
  const RowMatrixXd s = random_samples(3000, 20, 11);
  const RowMatrixXd q = random_samples(7, 20, 12);
  for (int k : {1, 2, 150, 2999, 3000}) expect_nearest_sets(s, q, k);
  // Below the size where the threshold is estimated from a subsample.
  expect_nearest_sets(random_samples(500, 20, 13), q, 40);
}

TEST(FeasibleSpace, NearestSetTiesAndAnUnrepresentativeSubsample) {
  // Every 16th sample near the query, the rest far: the subsample's threshold
  // keeps too few, and the full selection must take over.
  RowMatrixXd s = random_samples(3200, 20, 14);
  for (Eigen::Index i = 0; i < s.rows(); ++i)
    if (i % 16 != 0) s.row(i).array() += 5.0;
  const RowMatrixXd q = RowMatrixXd::Zero(2, 20);
  expect_nearest_sets(s, q, 1000);
  // Exact ties at the k-th distance: copies of one sample.
  for (Eigen::Index i = 1000; i < 2000; ++i) s.row(i) = s.row(16);
  expect_nearest_sets(s, q, 500);
  expect_nearest_sets(s, q, 1100);
}

// The principal-axes tree answers k = 1 queries only where the nearest sample
// is unique; with ties (duplicates, midpoints of two samples on a coarse
// grid) the main tree answers. Either way: the main tree's index and squared
// distance, bit for bit, as with no second tree at all.
TEST(FeasibleSpace, PrincipalAxesTreeGivesTheMainTreesAnswers) {
  std::mt19937 rng(41);
  RowMatrixXd s = random_samples(4000, 20, 40);
  s = (s * 4).array().round() / 4;                                        // a grid: many ties
  for (Eigen::Index i = 3000; i < 3300; ++i) s.row(i) = s.row(i - 3000);  // duplicates
  std::vector<Eigen::VectorXd> queries;
  std::uniform_int_distribution<int> pick(0, int(s.rows()) - 1);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int i = 0; i < 300; ++i) {
    const Eigen::VectorXd a = s.row(pick(rng)).transpose(), b = s.row(pick(rng)).transpose();
    queries.push_back(a);            // a sample (or a duplicated one)
    queries.push_back((a + b) / 2);  // exactly as far from a as from b
    queries.push_back(a + (a - b));  // off the data, as NM^d asks
    queries.push_back(a + 0.05 * Eigen::VectorXd::NullaryExpr(20, [&] { return g(rng); }));
  }
  FeasibleIndexParams none;
  none.principal_leaf_max_size = 0;
  const FeasibleSpace plain(s, none);
  for (int leaf : {1, 10, 40}) {
    FeasibleIndexParams p;
    p.principal_leaf_max_size = leaf;
    const FeasibleSpace fs(s, p);
    for (size_t i = 0; i < queries.size(); ++i) {
      double d = -1, d0 = -2;
      const std::ptrdiff_t got = fs.nearest(queries[i].data(), &d);
      ASSERT_EQ(got, plain.nearest(queries[i].data(), &d0)) << "leaf " << leaf << " query " << i;
      ASSERT_EQ(d, d0) << "leaf " << leaf << " query " << i;
      std::ptrdiff_t k1 = -1;
      fs.knn(queries[i].data(), 1, &k1, nullptr);
      ASSERT_EQ(k1, got);
    }
  }
  // One sample only: no second tree needed.
  const FeasibleSpace one(s.topRows(1));
  EXPECT_EQ(one.nearest(queries[0].data()), 0);
}

TEST(FeasibleSpace, SaveLoadRoundTripKeepsAnswers) {
  const RowMatrixXd s = random_samples(3000, 20, 8);
  const RowMatrixXd q = random_samples(300, 20, 9);
  for (const auto& p :
       {FeasibleIndexParams::single_exact(), FeasibleIndexParams::randomized(2, 8)}) {
    FeasibleSpace fs(s, p);
    const std::string path = temp_path(
        p.type == FeasibleIndexParams::Type::kKdTreeSingleExact ? "single" : "randomized");
    fs.save(path);
    const FeasibleSpace back = FeasibleSpace::load(path);
    std::remove(path.c_str());
    EXPECT_EQ(back.size(), fs.size());
    EXPECT_EQ(back.dim(), fs.dim());
    EXPECT_EQ(back.params().type, p.type);
    EXPECT_EQ(back.params().checks, p.checks);
    EXPECT_TRUE(back.samples() == fs.samples());
    // The randomized forest with an 8-leaf budget is approximate; identical
    // answers show the very same forest came back.
    for (Eigen::Index i = 0; i < q.rows(); ++i)
      ASSERT_EQ(back.nearest(q.row(i).data()), fs.nearest(q.row(i).data())) << "query " << i;
  }
}

TEST(FeasibleSpace, BadInputThrows) {
  RowMatrixXd empty(0, 20);
  EXPECT_THROW(FeasibleSpace{empty}, std::invalid_argument);
  RowMatrixXd nan = random_samples(10, 20, 10);
  nan(3, 4) = std::numeric_limits<double>::quiet_NaN();
  try {
    FeasibleSpace fs(nan);
    FAIL() << "expected an exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("row 3"), std::string::npos) << e.what();
  }
  FeasibleSpace fs(random_samples(10, 20, 11));
  double q[20] = {0};
  q[5] = std::numeric_limits<double>::infinity();
  EXPECT_THROW(fs.nearest(q), std::invalid_argument);
  q[5] = 0.0;
  std::ptrdiff_t idx[11];
  double d2[11];
  EXPECT_THROW(fs.knn(q, 0, idx, d2), std::invalid_argument);
  EXPECT_THROW(fs.knn(q, 11, idx, d2), std::invalid_argument);
  EXPECT_THROW(fs.sample(10), std::out_of_range);
  RowMatrixXd wrong = random_samples(4, 19, 12);
  RowMatrixXi i4(4, 1);
  RowMatrixXd d4(4, 1);
  EXPECT_THROW(fs.knn_batch(wrong, 1, i4, d4), std::invalid_argument);
  EXPECT_THROW(FeasibleSpace(random_samples(10, 20, 13), FeasibleIndexParams::randomized(0, 8)),
               std::invalid_argument);
  const std::string path = temp_path("garbage");
  {
    std::ofstream f(path, std::ios::binary);
    f << "not an index";
  }
  EXPECT_THROW(FeasibleSpace::load(path), std::invalid_argument);
  std::remove(path.c_str());
  EXPECT_THROW(FeasibleSpace::load(path + ".missing"), std::invalid_argument);
}

}  // namespace
}  // namespace handtrack
