#include "handtrack/tracker.hpp"

#include <omp.h>

#include <algorithm>
#include <exception>
#include <string>

#include "handtrack/error.hpp"

namespace handtrack {

std::vector<StageResult> run_stage(const HandEvaluator& evaluator, const Observation& obs,
                                   const ConstRowMatrixRef& fixed_states,
                                   const std::vector<RowMatrixXd>& simplices,
                                   const StageOptions& options, int num_threads) {
  const int n = int(options.free.size());
  const Eigen::Index m = fixed_states.rows();
  require(fixed_states.cols() == kStateDim, "fixed_states", "shape (M, 26)",
          "(" + std::to_string(m) + ", " + std::to_string(fixed_states.cols()) + ")");
  require(Eigen::Index(simplices.size()) == m, "simplices",
          "one simplex per fixed state (" + std::to_string(m) + ")",
          std::to_string(simplices.size()));
  require(n >= 1 && n <= kStateDim, "free", "1..26 state indices", std::to_string(n));
  for (int i : options.free)
    require(i >= 0 && i < kStateDim, "free", "indices in [0, 26)", std::to_string(i));
  for (const auto& s : simplices)
    require(s.rows() == n + 1 && s.cols() == n, "simplices",
            "shape (" + std::to_string(n + 1) + ", " + std::to_string(n) + ")",
            "(" + std::to_string(s.rows()) + ", " + std::to_string(s.cols()) + ")");
  if (options.two_stage)
    require(options.discrete.feasible != nullptr, "feasible", "a FeasibleSpace for NM^d", "none");
  require(obs.width == evaluator.projector().camera().width &&
              obs.height == evaluator.projector().camera().height,
          "observation", "the camera's image size",
          std::to_string(obs.width) + "x" + std::to_string(obs.height));
  for (Eigen::Index i = 0; i < m; ++i)
    HandModel::check_state(fixed_states.row(i).data(), "fixed_states");

  std::vector<StageResult> out(m);
  std::exception_ptr error;
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads)
  {
    ProjectedHand ws;
#pragma omp for schedule(dynamic, 1)
    for (Eigen::Index i = 0; i < m; ++i) {
      try {
        const Eigen::VectorXd start = fixed_states.row(i).transpose();
        SubspaceObjective f(std::make_unique<HandObjective>(evaluator, obs), start, options.free);
        NelderMeadResult r;
        bool converged;
        if (options.two_stage) {
          TwoStageResult t =
              two_stage_nelder_mead(f, simplices[i], options.discrete, options.continuous);
          converged = t.discrete.converged && t.continuous.converged;
          StageResult& s = out[i];
          s.nit = t.nit();
          s.nfev = t.nfev();
          r = std::move(t.continuous);
        } else {
          r = nelder_mead(f, simplices[i], options.continuous);
          converged = r.converged;
          out[i].nit = r.nit;
          out[i].nfev = r.nfev;
        }
        StageResult& s = out[i];
        s.converged = converged;
        s.best_objective = r.fun;
        s.best_state = f.expand(r.x);
        s.state = f.expand(r.centroid);  // Eq. 4
        for (int k = 0; k < kStateDim; ++k)
          s.state[k] = std::clamp(s.state[k], dof_lower()[k], dof_upper()[k]);
        s.log_likelihood = evaluator.evaluate(obs, s.state.data(), ws).log_likelihood;
        ++s.nfev;
      } catch (...) {
#pragma omp critical
        if (!error) error = std::current_exception();
      }
    }
  }
  if (error) std::rethrow_exception(error);
  return out;
}

}  // namespace handtrack
