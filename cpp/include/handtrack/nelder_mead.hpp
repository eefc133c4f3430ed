// Nelder-Mead simplex search (paper Sec. 3) and its two-stage form NM^d → NM^c
// (Sec. 3.2, Eq. 2), over any objective f: R^n → R, one simplex at a time or M
// simplices in parallel.
//
// Arithmetic and ordering follow scipy.optimize's _minimize_neldermead step for
// step (same formulas, same order of summation, stable sort of the vertices by
// f), so the continuous stage reproduces scipy's simplex exactly given the same
// initial simplex and coefficients. Differences, all deliberate:
//   * termination is Eq. 3, Σ_j ‖x_j^k − x_j^{k+1}‖² < eps (vertices followed
//     by identity, not by rank), or max_iter; scipy uses xatol/fatol.
//   * `nit` counts iterations done; scipy's nit starts at 1, so scipy with
//     maxiter = k + 1 has done k iterations.
//   * a NaN objective value is treated as +inf (an infeasible point).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "handtrack/feasible_space.hpp"
#include "handtrack/types.hpp"

namespace handtrack {

// An objective f(x), x of dim() doubles. evaluate() is non-const so that an
// instance may keep scratch buffers; one instance is used by one thread only.
class Objective {
 public:
  virtual ~Objective() = default;
  virtual int dim() const = 0;
  virtual double evaluate(const double* x) = 0;
};

// Makes one objective instance per worker thread in the batched calls. It is
// called serially (never concurrently), once per thread, before the search.
using ObjectiveFactory = std::function<std::unique_ptr<Objective>()>;

// Reflection ρ, expansion χ, contraction ψ, shrink σ.
struct NelderMeadCoefficients {
  double rho = 1.0;
  double chi = 2.0;
  double psi = 0.5;
  double sigma = 0.5;
  static NelderMeadCoefficients standard() { return {}; }
  // Gao & Han (2012), for high dimension n: ρ = 1, χ = 1 + 2/n,
  // ψ = 0.75 − 1/(2n), σ = 1 − 1/n (scipy's adaptive=True).
  static NelderMeadCoefficients adaptive(int n);
};

struct NelderMeadOptions {
  NelderMeadCoefficients coefficients;
  // Eq. 3: stop when Σ_j ‖x_j^k − x_j^{k+1}‖² < eps. eps = 0 never stops early.
  double eps = 1e-10;
  int max_iter = 1000;
  // NM^d when set: every new vertex's sub-vector x[finger_offset :
  // finger_offset + feasible->dim()] is replaced by its nearest sample in Ψ.
  // Not owned; must outlive the call.
  const FeasibleSpace* feasible = nullptr;
  int finger_offset = 0;
  // After projection a vertex can coincide with another one and the simplex
  // degenerates (it can then never span the space again). When set, such a
  // vertex is re-seeded with the nearest sample of its pre-projection point
  // that makes it distinct (deterministic: no random numbers involved).
  bool reseed_degenerate = true;
  // NM^d over Ψ alone (finger_offset 0, n = feasible->dim): f is evaluated
  // once per sample and remembered for the rest of the search. Turn off for
  // an objective that is not a function of x alone (e.g. noisy).
  bool memoize_samples = true;
  // Stop where a shrink would be (the contraction failed): the simplex is at
  // its scale of the objective, and a shrink would cost n evaluations.
  bool stop_at_shrink = false;
};

struct NelderMeadResult {
  RowMatrixXd simplex;       // (n+1, n), sorted by f ascending (row 0 best)
  Eigen::VectorXd fvals;     // (n+1,) f at each row of simplex
  Eigen::VectorXd centroid;  // (n,) Eq. 4: mean of the final vertices
  Eigen::VectorXd x;         // (n,) best vertex
  double fun = 0.0;          // f(x)
  bool converged = false;    // Eq. 3 met before max_iter
  int nit = 0;               // iterations done
  std::int64_t nfev = 0;     // objective evaluations
  int reseeds = 0;           // NM^d: degenerate vertices re-seeded
  int shrinks = 0;           // shrink steps (n evaluations each, less NM^d's cached ones)
  // NM^d over Ψ alone (finger_offset 0, n = feasible->dim): vertices whose f
  // was known from an earlier visit to the same sample, so not evaluated.
  std::int64_t cached = 0;
};

struct TwoStageResult {
  NelderMeadResult discrete;    // NM^d
  NelderMeadResult continuous;  // NM^c started from discrete.simplex; the answer
  int nit() const { return discrete.nit + continuous.nit; }
  std::int64_t nfev() const { return discrete.nfev + continuous.nfev; }
};

// (n+1, n) simplex: x0 and x0 + step_i e_i. Absolute steps per parameter
// (scipy's relative 5% default would give a 0.00025 rad step at 0 rad).
RowMatrixXd make_initial_simplex(const ConstVectorRef& x0, const ConstVectorRef& steps);

// One search from initial_simplex (n+1, n), n = f.dim(). If initial_fvals is
// given ((n+1,) values of f at the rows) they are not re-evaluated.
// Throws std::invalid_argument on wrong shapes, non-finite vertices or options.
NelderMeadResult nelder_mead(Objective& f, const ConstRowMatrixRef& initial_simplex,
                             const NelderMeadOptions& options,
                             const Eigen::VectorXd* initial_fvals = nullptr);

// Eq. 2: NM^d (discrete.feasible must be set) then NM^c (continuous.feasible
// must be null, usually a smaller eps) from the simplex NM^d converged to.
// continuous.fun <= discrete.fun always: NM never worsens its best vertex.
TwoStageResult two_stage_nelder_mead(Objective& f, const ConstRowMatrixRef& initial_simplex,
                                     const NelderMeadOptions& discrete,
                                     const NelderMeadOptions& continuous);

// M independent searches on up to num_threads OpenMP threads (0 = OpenMP
// default). Each thread owns one objective from make_objective. Results equal
// running the searches one at a time, whatever the thread count.
std::vector<NelderMeadResult> nelder_mead_batch(const ObjectiveFactory& make_objective,
                                                const std::vector<RowMatrixXd>& initial_simplices,
                                                const NelderMeadOptions& options,
                                                int num_threads = 0);
std::vector<TwoStageResult> two_stage_nelder_mead_batch(
    const ObjectiveFactory& make_objective, const std::vector<RowMatrixXd>& initial_simplices,
    const NelderMeadOptions& discrete, const NelderMeadOptions& continuous, int num_threads = 0);

// f restricted to a subset of the entries of a larger vector, the others held
// at fixed values: e.g. the hand likelihood over the 20 finger angles with the
// global pose fixed (free = 6..25), or over the global pose with the fingers
// fixed (free = 0..5).
class SubspaceObjective : public Objective {
 public:
  SubspaceObjective(std::unique_ptr<Objective> full, const ConstVectorRef& fixed_point,
                    std::vector<int> free_indices);
  // Free entries state[6:26] (kFingerOffset..) or state[0:6] of a 26-D state.
  static std::unique_ptr<SubspaceObjective> fingers(std::unique_ptr<Objective> full,
                                                    const ConstVectorRef& state);
  static std::unique_ptr<SubspaceObjective> global(std::unique_ptr<Objective> full,
                                                   const ConstVectorRef& state);
  int dim() const override { return int(free_.size()); }
  double evaluate(const double* x) override;
  // The full vector for a sub-vector x (e.g. to turn a result back into a state).
  Eigen::VectorXd expand(const ConstVectorRef& x) const;

 private:
  std::unique_ptr<Objective> full_;
  Eigen::VectorXd point_;  // full vector; free entries overwritten per call
  std::vector<int> free_;
};

// Classic test functions, for tests and benchmarks: "sphere" (Σ x², minimum 0
// at 0), "quadratic" (Σ (i+1)(x_i − 1)², minimum 0 at 1), "rosenbrock"
// (minimum 0 at 1), "griewank" (minimum 0 at 0), "shekel" (n = 4, m = 10,
// minimum −10.5364 at ≈ (4, 4, 4, 4)), "six_hump_camel" (n = 2, minimum
// −1.031628 at ±(0.0898, −0.7126)). Throws std::invalid_argument on an unknown
// name or a dimension the function does not have.
std::unique_ptr<Objective> make_test_objective(const std::string& name, int n);

}  // namespace handtrack
