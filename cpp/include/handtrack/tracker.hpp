// The C++ half of the Monte Carlo Nelder-Mead tracker (Sec. 4): one call
// runs one search stage — many simplices, each over a subset of the state
// with the rest of that simplex's state held fixed — on several threads.
// The particle bookkeeping (drawing, weights, resampling) lives in Python.
#pragma once

#include <vector>

#include "handtrack/evaluator.hpp"
#include "handtrack/nelder_mead.hpp"

namespace handtrack {

struct StageOptions {
  std::vector<int> free;         // state indices searched (e.g. 6..25 fingers, 0..5 global)
  bool two_stage = false;        // NM^d then NM^c (Eq. 2); false: NM^c only
  NelderMeadOptions discrete;    // NM^d (its `feasible` must be set when two_stage)
  NelderMeadOptions continuous;  // NM^c
};

struct StageResult {
  Eigen::VectorXd state;       // (26,) the new particle: Eq. 4 centroid, clamped to limits
  Eigen::VectorXd best_state;  // (26,) best vertex of the final simplex
  double log_likelihood = 0;   // log p(z | state): the particle's log weight (Sec. 4)
  double best_objective = 0;   // f at the best vertex
  bool converged = false;      // Eq. 3 met (both stages when two_stage)
  int nit = 0;
  std::int64_t nfev = 0;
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
