// Nelder-Mead: hand-worked steps, known minima, NM^d on Ψ, degeneracy
// re-seeding, two-stage, batched = serial, subspace objectives, bad input.
// The step-for-step comparison with scipy is in tests/python/test_nelder_mead.py.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>
#include <stdexcept>
#include <vector>

#include "handtrack/nelder_mead.hpp"
#include "handtrack/state.hpp"

namespace handtrack {
namespace {

// Records every point it is evaluated at.
class Recording : public Objective {
 public:
  explicit Recording(std::unique_ptr<Objective> f) : f_(std::move(f)) {}
  int dim() const override { return f_->dim(); }
  double evaluate(const double* x) override {
    seen.emplace_back(x, x + dim());
    return f_->evaluate(x);
  }
  std::vector<std::vector<double>> seen;

 private:
  std::unique_ptr<Objective> f_;
};

RowMatrixXd random_rows(int n, int d, double scale, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-scale, scale);
  RowMatrixXd s(n, d);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < d; ++j) s(i, j) = u(rng);
  return s;
}

bool is_sample(const FeasibleSpace& fs, const double* x) {
  double d2 = 0.0;
  fs.nearest(x, &d2);
  return d2 == 0.0;
}

TEST(NelderMead, FirstStepByHand) {
  // Sphere from {(1,1), (2,1), (1,2)}: f = 2, 5, 5. Ties keep input order, so
  // (1,2) is the worst; centroid (1.5, 1); reflection (2, 0) with f = 4 < 5 is
  // accepted.
  auto f = make_test_objective("sphere", 2);
  RowMatrixXd s(3, 2);
  s << 1, 1, 2, 1, 1, 2;
  NelderMeadOptions o;
  o.max_iter = 1;
  o.eps = 0.0;
  const auto r = nelder_mead(*f, s, o);
  RowMatrixXd expect(3, 2);
  expect << 1, 1, 2, 0, 2, 1;
  EXPECT_EQ(r.simplex, expect);
  EXPECT_EQ(r.fvals, Eigen::Vector3d(2, 4, 5));
  EXPECT_EQ(r.nit, 1);
  EXPECT_EQ(r.nfev, 4);
  EXPECT_FALSE(r.converged);
  EXPECT_TRUE(r.centroid.isApprox(Eigen::Vector2d(5.0 / 3, 2.0 / 3)));  // Eq. 4
}

TEST(NelderMead, ShrinkWhenNothingImproves) {
  // Inside contraction fails on a function with its minimum at a vertex and a
  // wall elsewhere, so the simplex shrinks towards the best vertex.
  class Wall : public Objective {
   public:
    int dim() const override { return 1; }
    double evaluate(const double* x) override { return x[0] == 0.0 ? 0.0 : 1.0; }
  } f;
  RowMatrixXd s(2, 1);
  s << 0.0, 1.0;
  NelderMeadOptions o;
  o.max_iter = 1;
  o.eps = 0.0;
  const auto r = nelder_mead(f, s, o);
  EXPECT_EQ(r.simplex(0, 0), 0.0);
  EXPECT_EQ(r.simplex(1, 0), 0.5);   // σ = 0.5
  EXPECT_EQ(r.nfev, 2 + 1 + 1 + 1);  // initial, reflection, inside contraction, shrink
}

TEST(NelderMead, AdaptiveCoefficientsAreGaoHan) {
  const auto c = NelderMeadCoefficients::adaptive(20);
  EXPECT_DOUBLE_EQ(c.rho, 1.0);
  EXPECT_DOUBLE_EQ(c.chi, 1.1);
  EXPECT_DOUBLE_EQ(c.psi, 0.725);
  EXPECT_DOUBLE_EQ(c.sigma, 0.95);
}

TEST(NelderMead, ConvergesOnQuadraticPerEq3) {
  auto f = make_test_objective("quadratic", 5);
  const RowMatrixXd s =
      make_initial_simplex(Eigen::VectorXd::Zero(5), Eigen::VectorXd::Constant(5, 0.5));
  NelderMeadOptions o;
  o.eps = 1e-20;
  o.max_iter = 5000;
  const auto r = nelder_mead(*f, s, o);
  EXPECT_TRUE(r.converged);
  EXPECT_LT(r.nit, 5000);
  EXPECT_LT((r.x - Eigen::VectorXd::Ones(5)).norm(), 1e-5);
  EXPECT_LT(r.fun, 1e-10);
  EXPECT_LE(r.fun, r.fvals.maxCoeff());
  // Eq. 4: the centroid is the mean of the final vertices.
  EXPECT_TRUE(r.centroid.isApprox(r.simplex.colwise().mean().transpose(), 1e-14));
}

TEST(NelderMead, IterationCapReportsNotConverged) {
  auto f = make_test_objective("rosenbrock", 10);
  const RowMatrixXd s =
      make_initial_simplex(Eigen::VectorXd::Zero(10), Eigen::VectorXd::Constant(10, 0.3));
  NelderMeadOptions o;
  o.max_iter = 7;
  const auto r = nelder_mead(*f, s, o);
  EXPECT_FALSE(r.converged);
  EXPECT_EQ(r.nit, 7);
}

// Several random starts; adaptive coefficients; restart from the result with a
// fresh simplex until it stops improving (the usual cure for NM stalling in
// high dimension).
double restarted_minimum(Objective& f, Eigen::VectorXd x, double step, int restarts) {
  NelderMeadOptions o;
  o.coefficients = NelderMeadCoefficients::adaptive(f.dim());
  o.eps = 1e-24;
  o.max_iter = 20000;
  double best = f.evaluate(x.data());
  for (int k = 0; k < restarts; ++k) {
    const auto r =
        nelder_mead(f, make_initial_simplex(x, Eigen::VectorXd::Constant(f.dim(), step)), o);
    x = r.x;
    best = r.fun;
  }
  return best;
}

TEST(NelderMead, Griewank10DFromSeveralStarts) {
  auto f = make_test_objective("griewank", 10);
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> u(-2.0, 2.0);
  for (int start = 0; start < 4; ++start) {
    Eigen::VectorXd x0(10);
    for (int i = 0; i < 10; ++i) x0[i] = u(rng);
    EXPECT_LT(restarted_minimum(*f, x0, 1.0, 4), 1e-8) << "start " << start;
  }
}

TEST(NelderMead, ShekelAndSixHumpCamel) {
  auto shekel = make_test_objective("shekel", 4);
  const Eigen::Vector4d x0(3.0, 3.0, 3.0, 3.0);
  NelderMeadOptions o;
  o.eps = 1e-24;
  o.max_iter = 5000;
  const auto r = nelder_mead(*shekel, make_initial_simplex(x0, Eigen::Vector4d::Constant(1.0)), o);
  EXPECT_NEAR(r.fun, -10.5364, 1e-4);  // f* = -10.5364 (4 digits), x* ≈ (4, 4, 4, 4)
  EXPECT_LT((r.x - Eigen::Vector4d::Constant(4.0)).norm(), 0.01);

  auto camel = make_test_objective("six_hump_camel", 2);
  for (const Eigen::Vector2d& start : {Eigen::Vector2d(0.5, -0.5), Eigen::Vector2d(-0.5, 0.5)}) {
    const auto c = nelder_mead(*camel, make_initial_simplex(start, Eigen::Vector2d(0.2, 0.2)), o);
    EXPECT_NEAR(c.fun, -1.0316284534898774, 1e-9);
    EXPECT_NEAR(std::abs(c.x[0]), 0.08984201, 1e-4);
    EXPECT_NEAR(std::abs(c.x[1]), 0.71265640, 1e-4);
  }
}

TEST(NelderMead, DiscreteStageOnlyVisitsSamples) {
  const RowMatrixXd psi = random_rows(2000, 5, 2.0, 3);
  const FeasibleSpace fs(psi);
  Recording f(make_test_objective("quadratic", 5));
  NelderMeadOptions o;
  o.feasible = &fs;
  o.eps = 1e-12;
  o.max_iter = 500;
  const RowMatrixXd s0 =
      make_initial_simplex(Eigen::VectorXd::Zero(5), Eigen::VectorXd::Constant(5, 0.8));
  const auto r = nelder_mead(f, s0, o);
  ASSERT_FALSE(f.seen.empty());
  for (const auto& x : f.seen) ASSERT_TRUE(is_sample(fs, x.data()));
  for (Eigen::Index j = 0; j < r.simplex.rows(); ++j)
    EXPECT_TRUE(is_sample(fs, r.simplex.row(j).data()));
  EXPECT_EQ(r.nfev, std::int64_t(f.seen.size()));
  // The vertices stay distinct (re-seeded where projection made them coincide).
  std::set<std::vector<double>> distinct;
  for (Eigen::Index j = 0; j < r.simplex.rows(); ++j)
    distinct.insert(std::vector<double>(r.simplex.row(j).data(), r.simplex.row(j).data() + 5));
  EXPECT_EQ(distinct.size(), 6u);
}

TEST(NelderMead, DiscreteStageEvaluatesEachSampleOnce) {
  // NM^d over Ψ alone memoises f per sample: the same search as without the
  // memo (f is deterministic), with fewer evaluations.
  const RowMatrixXd psi = random_rows(3000, 5, 2.0, 7);
  const FeasibleSpace fs(psi);
  NelderMeadOptions o;
  o.feasible = &fs;
  o.eps = 1e-12;
  o.max_iter = 300;
  const RowMatrixXd s0 =
      make_initial_simplex(Eigen::VectorXd::Zero(5), Eigen::VectorXd::Constant(5, 0.8));
  Recording memo_f(make_test_objective("rosenbrock", 5));
  const auto memo = nelder_mead(memo_f, s0, o);
  o.memoize_samples = false;
  Recording plain_f(make_test_objective("rosenbrock", 5));
  const auto plain = nelder_mead(plain_f, s0, o);

  EXPECT_EQ(memo.simplex, plain.simplex);
  EXPECT_EQ(memo.fvals, plain.fvals);
  EXPECT_EQ(memo.nit, plain.nit);
  EXPECT_EQ(memo.converged, plain.converged);
  EXPECT_EQ(plain.cached, 0);
  EXPECT_GT(memo.cached, 0);
  EXPECT_EQ(memo.nfev + memo.cached, plain.nfev);
  EXPECT_EQ(memo.nfev, std::int64_t(memo_f.seen.size()));
  const std::set<std::vector<double>> distinct(memo_f.seen.begin(), memo_f.seen.end());
  EXPECT_EQ(distinct.size(), memo_f.seen.size());  // no sample evaluated twice
  const std::set<std::vector<double>> plain_distinct(plain_f.seen.begin(), plain_f.seen.end());
  EXPECT_EQ(plain_distinct, distinct);  // the same samples, revisited without the memo
}

TEST(NelderMead, DiscreteStageWithFingerOffsetProjectsOnlyTheFingers) {
  // x = (2 free "global" entries, 3 "finger" entries on Ψ).
  const RowMatrixXd psi = random_rows(800, 3, 2.0, 4);
  const FeasibleSpace fs(psi);
  Recording f(make_test_objective("quadratic", 5));
  NelderMeadOptions o;
  o.feasible = &fs;
  o.finger_offset = 2;
  o.max_iter = 100;
  const auto r = nelder_mead(
      f, make_initial_simplex(Eigen::VectorXd::Zero(5), Eigen::VectorXd::Constant(5, 0.5)), o);
  bool global_moved_off_grid = false;
  for (const auto& x : f.seen) {
    ASSERT_TRUE(is_sample(fs, x.data() + 2));
    global_moved_off_grid = global_moved_off_grid || (x[0] != 0.0 && x[0] != 0.5);
  }
  EXPECT_TRUE(global_moved_off_grid);
  for (Eigen::Index j = 0; j < r.simplex.rows(); ++j)
    EXPECT_TRUE(is_sample(fs, r.simplex.row(j).data() + 2));
}

TEST(NelderMead, DegenerateSimplexIsReseeded) {
  // Ψ: a coarse 2-D grid (spacing 1). The initial vertices (0.1, 0.1),
  // (0.2, 0), (0, 0.3) all project onto (0, 0): without re-seeding the simplex
  // is a single point.
  RowMatrixXd grid(121, 2);
  for (int i = 0; i < 11; ++i)
    for (int j = 0; j < 11; ++j) grid.row(i * 11 + j) << i - 5.0, j - 5.0;
  const FeasibleSpace fs(grid);
  auto f = make_test_objective("quadratic", 2);  // minimum at (1, 1): a grid point
  RowMatrixXd s0(3, 2);
  s0 << 0.1, 0.1, 0.2, 0.0, 0.0, 0.3;
  NelderMeadOptions o;
  o.feasible = &fs;
  o.max_iter = 200;

  o.reseed_degenerate = false;
  o.max_iter = 0;
  const auto collapsed = nelder_mead(*f, s0, o);
  EXPECT_EQ(collapsed.simplex.row(0), collapsed.simplex.row(1));
  EXPECT_EQ(collapsed.simplex.row(1), collapsed.simplex.row(2));

  o.reseed_degenerate = true;
  o.max_iter = 200;
  const auto r = nelder_mead(*f, s0, o);
  EXPECT_GE(r.reseeds, 2);
  EXPECT_NE(r.simplex.row(0), r.simplex.row(1));
  EXPECT_NE(r.simplex.row(1), r.simplex.row(2));
  EXPECT_NE(r.simplex.row(0), r.simplex.row(2));
  EXPECT_EQ(r.x, Eigen::Vector2d(1.0, 1.0));  // the grid minimum is reached
  EXPECT_TRUE(r.converged);
}

TEST(NelderMead, TwoStageIsNeverWorseThanDiscrete) {
  const RowMatrixXd psi = random_rows(3000, 6, 3.0, 5);
  const FeasibleSpace fs(psi);
  auto f = make_test_objective("quadratic", 6);
  NelderMeadOptions d, c;
  d.feasible = &fs;
  d.eps = 1e-8;
  d.max_iter = 300;
  c.eps = 1e-20;
  c.max_iter = 5000;
  for (unsigned seed = 0; seed < 5; ++seed) {
    const RowMatrixXd s0 = random_rows(7, 6, 2.0, 100 + seed);
    const auto r = two_stage_nelder_mead(*f, s0, d, c);
    EXPECT_LE(r.continuous.fun, r.discrete.fun);
    EXPECT_LT(r.continuous.fun, 1e-9) << "seed " << seed;
    EXPECT_EQ(r.nit(), r.discrete.nit + r.continuous.nit);
    // NM^c started from NM^d's simplex and did not re-evaluate it.
    EXPECT_EQ(r.nfev(), r.discrete.nfev + r.continuous.nfev);
  }
}

TEST(NelderMead, BatchEqualsSerial) {
  const RowMatrixXd psi = random_rows(3000, 8, 3.0, 6);
  const FeasibleSpace fs(psi);
  std::vector<RowMatrixXd> starts;
  for (unsigned i = 0; i < 9; ++i) starts.push_back(random_rows(9, 8, 2.0, 200 + i));
  const ObjectiveFactory factory = [] { return make_test_objective("rosenbrock", 8); };
  NelderMeadOptions d, c;
  d.feasible = &fs;
  d.eps = 1e-8;
  d.max_iter = 200;
  c.eps = 1e-16;
  c.max_iter = 2000;
  for (int threads : {1, 2, 4}) {
    const auto batch = two_stage_nelder_mead_batch(factory, starts, d, c, threads);
    const auto plain = nelder_mead_batch(factory, starts, c, threads);
    ASSERT_EQ(batch.size(), starts.size());
    for (size_t i = 0; i < starts.size(); ++i) {
      auto f = factory();
      const auto one = two_stage_nelder_mead(*f, starts[i], d, c);
      EXPECT_EQ(batch[i].continuous.simplex, one.continuous.simplex);
      EXPECT_EQ(batch[i].discrete.simplex, one.discrete.simplex);
      EXPECT_EQ(batch[i].continuous.fvals, one.continuous.fvals);
      EXPECT_EQ(batch[i].nfev(), one.nfev());
      EXPECT_EQ(batch[i].continuous.converged, one.continuous.converged);
      const auto p = nelder_mead(*f, starts[i], c);
      EXPECT_EQ(plain[i].simplex, p.simplex);
      EXPECT_EQ(plain[i].nit, p.nit);
    }
  }
}

// A 26-D stand-in for the hand likelihood: distance to a target state.
class StateObjective : public Objective {
 public:
  explicit StateObjective(Eigen::VectorXd target) : target_(std::move(target)) {}
  int dim() const override { return kStateDim; }
  double evaluate(const double* x) override {
    return (Eigen::Map<const Eigen::VectorXd>(x, kStateDim) - target_).squaredNorm();
  }

 private:
  Eigen::VectorXd target_;
};

TEST(NelderMead, SubspaceObjectiveFingersAndGlobal) {
  Eigen::VectorXd target = Eigen::VectorXd::LinSpaced(kStateDim, -0.5, 0.7);
  Eigen::VectorXd state = Eigen::VectorXd::Zero(kStateDim);
  state.head(kNumGlobalDofs) = target.head(kNumGlobalDofs);  // global pose already right
  auto fingers = SubspaceObjective::fingers(std::make_unique<StateObjective>(target), state);
  ASSERT_EQ(fingers->dim(), kNumFingerDofs);
  NelderMeadOptions o;
  o.coefficients = NelderMeadCoefficients::adaptive(kNumFingerDofs);
  o.eps = 1e-24;
  o.max_iter = 40000;
  auto r = nelder_mead(*fingers,
                       make_initial_simplex(Eigen::VectorXd::Zero(kNumFingerDofs),
                                            Eigen::VectorXd::Constant(kNumFingerDofs, 0.2)),
                       o);
  for (int k = 0; k < 3; ++k)  // restarts, as in Griewank above
    r = nelder_mead(*fingers,
                    make_initial_simplex(r.x, Eigen::VectorXd::Constant(kNumFingerDofs, 0.05)), o);
  EXPECT_LT((r.x - target.tail(kNumFingerDofs)).norm(), 1e-4);
  const Eigen::VectorXd full = fingers->expand(r.x);
  EXPECT_EQ(full.head(kNumGlobalDofs), target.head(kNumGlobalDofs));

  Eigen::VectorXd state2 = target;
  state2.head(kNumGlobalDofs).setZero();
  auto global = SubspaceObjective::global(std::make_unique<StateObjective>(target), state2);
  ASSERT_EQ(global->dim(), kNumGlobalDofs);
  const auto g = nelder_mead(
      *global, make_initial_simplex(Eigen::VectorXd::Zero(6), Eigen::VectorXd::Constant(6, 0.3)),
      o);
  EXPECT_LT((g.x - target.head(kNumGlobalDofs)).norm(), 1e-6);
}

TEST(NelderMead, BadInputThrows) {
  auto f = make_test_objective("sphere", 3);
  NelderMeadOptions o;
  EXPECT_THROW(nelder_mead(*f, RowMatrixXd::Zero(3, 3), o), std::invalid_argument);
  RowMatrixXd s = make_initial_simplex(Eigen::VectorXd::Zero(3), Eigen::VectorXd::Ones(3));
  s(2, 1) = std::nan("");
  EXPECT_THROW(nelder_mead(*f, s, o), std::invalid_argument);
  s(2, 1) = 0.0;
  o.coefficients.psi = 1.5;
  EXPECT_THROW(nelder_mead(*f, s, o), std::invalid_argument);
  o.coefficients = {};
  o.max_iter = -1;
  EXPECT_THROW(nelder_mead(*f, s, o), std::invalid_argument);
  o.max_iter = 10;
  const FeasibleSpace fs(random_rows(10, 2, 1.0, 1));
  o.feasible = &fs;
  o.finger_offset = 2;  // 2 + 2 > 3
  EXPECT_THROW(nelder_mead(*f, s, o), std::invalid_argument);
  o.feasible = nullptr;
  NelderMeadOptions c;
  EXPECT_THROW(two_stage_nelder_mead(*f, s, o, c), std::invalid_argument);  // NM^d needs Ψ
  EXPECT_THROW(make_initial_simplex(Eigen::VectorXd::Zero(3), Eigen::VectorXd::Zero(3)),
               std::invalid_argument);
  EXPECT_THROW(make_test_objective("nope", 3), std::invalid_argument);
  EXPECT_THROW(make_test_objective("shekel", 3), std::invalid_argument);
  EXPECT_THROW(nelder_mead_batch(ObjectiveFactory(), {s}, o), std::invalid_argument);
  const ObjectiveFactory wrong_dim = [] { return make_test_objective("sphere", 4); };
  EXPECT_THROW(nelder_mead_batch(wrong_dim, {s}, o), std::invalid_argument);
}

TEST(NelderMead, ObjectiveExceptionInBatchPropagates) {
  class Throws : public Objective {
   public:
    int dim() const override { return 2; }
    double evaluate(const double*) override { throw std::runtime_error("likelihood failed"); }
  };
  const ObjectiveFactory factory = [] { return std::make_unique<Throws>(); };
  std::vector<RowMatrixXd> starts(
      4, make_initial_simplex(Eigen::VectorXd::Zero(2), Eigen::VectorXd::Ones(2)));
  EXPECT_THROW(nelder_mead_batch(factory, starts, NelderMeadOptions(), 2), std::runtime_error);
}

}  // namespace
}  // namespace handtrack
