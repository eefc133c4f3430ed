#include "handtrack/tracker.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "handtrack/error.hpp"

namespace handtrack {

double clutter_edge_log(const Observation& obs, const LikelihoodModel& model, int count,
                        unsigned seed) {
  require(count >= 1 && count <= 1000000, "count", "1..1000000 samples", std::to_string(count));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> ux(0.0f, float(obs.width - 1)),
      uy(0.0f, float(obs.height - 1));
  std::uniform_real_distribution<float> ua(0.0f, float(2 * M_PI));
  std::vector<EdgeSample> samples(count);
  for (EdgeSample& e : samples) {
    e.x_px = ux(rng);
    e.y_px = uy(rng);
    const float a = ua(rng);
    e.nx = std::cos(a);
    e.ny = std::sin(a);
    e.visible = true;
  }
  return edge_log_likelihood(obs, samples.data(), count, model) / count;
}

namespace {
// What the hidden samples add to log p under the ScoreOptions policy.
double hidden_credit(const HandEvaluator& evaluator, const ScoreOptions& score,
                     const LikelihoodParts& parts) {
  const int hidden = evaluator.projector().config().num_samples - parts.visible_samples;
  const double mean = parts.visible_samples > 0 ? parts.edge_log / parts.visible_samples : 0.0;
  double per_sample = 0;
  switch (score.hidden) {
    case ScoreOptions::Hidden::kDrop:
      return 0.0;
    case ScoreOptions::Hidden::kConstant:
      per_sample = score.hidden_sample_log;
      break;
    case ScoreOptions::Hidden::kMean:
      per_sample = mean;
      break;
    case ScoreOptions::Hidden::kBlend:
      per_sample = score.hidden_blend * mean + (1 - score.hidden_blend) * score.hidden_sample_log;
      break;
  }
  return evaluator.likelihood().config().edge_weight * per_sample * hidden;
}
}  // namespace

double tracking_log_likelihood(const HandEvaluator& evaluator, const Observation& obs,
                               const double* state, const ScoreOptions& score, ProjectedHand& ws) {
  const LikelihoodParts p = evaluator.evaluate(obs, state, ws);
  return p.log_likelihood + hidden_credit(evaluator, score, p);
}

TrackingObjective::TrackingObjective(const HandEvaluator& evaluator, const Observation& obs,
                                     const ScoreOptions& score, const double* prior_mean)
    : evaluator_(evaluator),
      obs_(obs),
      score_(score),
      prior_mean_(Eigen::Map<const Eigen::VectorXd>(prior_mean, kStateDim)) {}

double TrackingObjective::evaluate(const double* x) {
  LikelihoodParts parts;
  double f = evaluator_.objective(obs_, x, ws_, &parts);  // -log p + limit penalty
  if (std::isfinite(f)) f -= hidden_credit(evaluator_, score_, parts);
  if (score_.prior_sigma.size() == kStateDim) {
    for (int i = 0; i < kStateDim; ++i) {
      const double s = score_.prior_sigma[i];
      if (s > 0 && std::isfinite(s)) {
        const double d = (x[i] - prior_mean_[i]) / s;
        f += 0.5 * d * d;
      }
    }
  }
  return f;
}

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
  require(options.score.prior_sigma.size() == 0 || options.score.prior_sigma.size() == kStateDim,
          "prior_sigma", "26 values or none", std::to_string(options.score.prior_sigma.size()));
  if (options.two_stage)
    require(options.discrete.feasible != nullptr, "feasible", "a FeasibleSpace for NM^d", "none");
  require(obs.width == evaluator.projector().camera().width &&
              obs.height == evaluator.projector().camera().height,
          "observation", "the camera's image size",
          std::to_string(obs.width) + "x" + std::to_string(obs.height));
  for (Eigen::Index i = 0; i < m; ++i)
    HandModel::check_state(fixed_states.row(i).data(), "fixed_states");

  std::vector<StageResult> out(m);
  FirstError error;
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads)
  {
    ProjectedHand ws;
#pragma omp for schedule(dynamic, 1)
    for (Eigen::Index i = 0; i < m; ++i) {
      error.run([&] {
        const Eigen::VectorXd start = fixed_states.row(i).transpose();
        SubspaceObjective f(
            std::make_unique<TrackingObjective>(evaluator, obs, options.score, start.data()), start,
            options.free);
        NelderMeadResult r;
        bool converged;
        require(
            options.score.prior_sigma.size() == 0 || options.score.prior_sigma.size() == kStateDim,
            "prior_sigma", "26 values or none", std::to_string(options.score.prior_sigma.size()));
        if (options.two_stage) {
          TwoStageResult t =
              two_stage_nelder_mead(f, simplices[i], options.discrete, options.continuous);
          converged = t.discrete.converged && t.continuous.converged;
          StageResult& s = out[i];
          s.nit = t.nit();
          s.nfev = t.nfev();
          s.shrinks_discrete = t.discrete.shrinks;
          r = std::move(t.continuous);
        } else {
          r = nelder_mead(f, simplices[i], options.continuous);
          converged = r.converged;
          out[i].nit = r.nit;
          out[i].nfev = r.nfev;
        }
        StageResult& s = out[i];
        s.shrinks_continuous = r.shrinks;
        s.converged = converged;
        s.best_objective = r.fun;
        s.best_state = f.expand(r.x);
        s.state = f.expand(r.centroid);  // Eq. 4
        for (int k = 0; k < kStateDim; ++k)
          s.state[k] = std::clamp(s.state[k], dof_lower()[k], dof_upper()[k]);
        s.log_likelihood =
            tracking_log_likelihood(evaluator, obs, s.state.data(), options.score, ws);
        ++s.nfev;
      });
    }
  }
  error.rethrow();
  return out;
}

}  // namespace handtrack
