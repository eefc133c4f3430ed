// The C++ half of the Monte Carlo Nelder-Mead tracker (Sec. 4): one call
// runs one search stage — many simplices, each over a subset of the state
// with the rest of that simplex's state held fixed — on several threads.
// The particle bookkeeping (drawing, weights, resampling) lives in Python.
#pragma once

#include <vector>

#include "handtrack/evaluator.hpp"
#include "handtrack/nelder_mead.hpp"

namespace handtrack {

// How the tracker scores a state, on top of the Sec. 5 likelihood.
//
// Hidden edge samples: the paper drops them from the product of Eq. 5, but
// log p_k is positive on average even for a wrong hypothesis (clutter and
// the hand's own inner edges fall in the search window), so a pose that
// shows more outline scores higher just for showing it — a bias towards
// open, unoccluded hands that loses curled fingers. The policies:
//   kDrop:     as the paper (hidden samples contribute nothing);
//   kConstant: each hidden sample scores `hidden_sample_log` (e.g. what a
//              random sample scores on this frame, clutter_edge_log);
//   kMean:     each hidden sample scores the mean log p_k of the visible
//              ones, i.e. the edge term is K times the mean over visible
//              samples: a match quality that no longer grows with the
//              amount of outline shown;
//   kBlend:    hidden_blend x the mean + (1 - hidden_blend) x
//              hidden_sample_log. Under kMean a pose that hides its badly
//              fitting outline loses nothing by hiding it; under kConstant
//              hiding costs, and open hands win. The blend charges half.
//
// Temporal prior (beyond the paper; off when prior_sigma is empty): a
// Gaussian around each search's start state, sigma per DOF (rad, mm); <= 0
// or inf leaves that DOF free.
struct ScoreOptions {
  enum class Hidden { kDrop, kConstant, kMean, kBlend };
  Hidden hidden = Hidden::kMean;
  double hidden_sample_log = 0.0;  // kConstant and kBlend
  double hidden_blend = 0.5;       // kBlend only: the mean's weight, in [0, 1]
  Eigen::VectorXd prior_sigma;     // (26,) or empty
};

// Mean log p_k (Sec. 5 edge term) of `count` samples at random positions and
// normal directions over the image: what a sample on clutter alone scores.
// Deterministic for a given seed.
double clutter_edge_log(const Observation& obs, const LikelihoodModel& model, int count = 4096,
                        unsigned seed = 0);

// log p(z | x) with hidden samples credited as in ScoreOptions (no prior).
double tracking_log_likelihood(const HandEvaluator& evaluator, const Observation& obs,
                               const double* state, const ScoreOptions& score, ProjectedHand& ws);

// The NM objective of one search: -(tracking log-likelihood) + limit
// penalty + temporal prior around `prior_mean` (26 values).
class TrackingObjective : public Objective {
 public:
  TrackingObjective(const HandEvaluator& evaluator, const Observation& obs,
                    const ScoreOptions& score, const double* prior_mean);
  int dim() const override { return kStateDim; }
  double evaluate(const double* x) override;

 private:
  const HandEvaluator& evaluator_;
  const Observation& obs_;
  const ScoreOptions& score_;
  Eigen::VectorXd prior_mean_;
  ProjectedHand ws_;
};

struct StageOptions {
  std::vector<int> free;         // state indices searched (e.g. 6..25 fingers, 0..5 global)
  bool two_stage = false;        // NM^d then NM^c (Eq. 2); false: NM^c only
  NelderMeadOptions discrete;    // NM^d (its `feasible` must be set when two_stage)
  NelderMeadOptions continuous;  // NM^c
  ScoreOptions score;
};

struct StageResult {
  Eigen::VectorXd state;       // (26,) the new particle: Eq. 4 centroid, clamped to limits
  Eigen::VectorXd best_state;  // (26,) best vertex of the final simplex
  double log_likelihood = 0;   // log p(z | state): the particle's log weight (Sec. 4)
  double best_objective = 0;   // f at the best vertex
  bool converged = false;      // Eq. 3 met (both stages when two_stage)
  int nit = 0;
  std::int64_t nfev = 0;
  int shrinks_discrete = 0;    // NM^d shrink steps (two_stage only)
  int shrinks_continuous = 0;  // NM^c shrink steps
};

// Runs M searches. fixed_states (M, 26): each search's starting state, whose
// entries outside `free` stay fixed; simplices[i]: (n+1, n) initial simplex
// over the free entries, n = free.size(). Results equal running the searches
// one by one, whatever the number of threads.
std::vector<StageResult> run_stage(const HandEvaluator& evaluator, const Observation& obs,
                                   const ConstRowMatrixRef& fixed_states,
                                   const std::vector<RowMatrixXd>& simplices,
                                   const StageOptions& options, int num_threads = 0);

}  // namespace handtrack
