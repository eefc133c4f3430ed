// The hand likelihood p(z | x) of a whole state: forward kinematics,
// projection (edge samples, occlusion, silhouette) and the Sec. 5 likelihood,
// glued together. `HandEvaluator` is immutable and shared by all threads;
// each thread brings its own `ProjectedHand` workspace.
#pragma once

#include <memory>
#include <vector>

#include "handtrack/image_cues.hpp"
#include "handtrack/likelihood.hpp"
#include "handtrack/nelder_mead.hpp"
#include "handtrack/projection.hpp"

namespace handtrack {

class HandEvaluator {
 public:
  HandEvaluator(const Projector& projector, const LikelihoodConfig& config);

  const Projector& projector() const { return projector_; }
  const LikelihoodModel& likelihood() const { return likelihood_; }

  // log p(z | x) and its parts for one state (26 values); `ws` is scratch.
  LikelihoodParts evaluate(const Observation& obs, const double* state, ProjectedHand& ws) const;
  // Batched over states (N, 26): log p for each, threads over N. Equal,
  // bit for bit, to a loop of evaluate().
  Eigen::VectorXd log_likelihood(const Observation& obs, const ConstRowMatrixRef& states,
                                 int num_threads = 0) const;

  // Objective f(x) = -log p(z | x) (Eq. 5 in log space), plus a quadratic
  // penalty outside the joint limits (the state is clamped into the limits
  // before it is evaluated, so the search sees a continuous, bounded cost).
  // `parts`, if given, receives the likelihood's terms at the clamped state.
  double objective(const Observation& obs, const double* state, ProjectedHand& ws,
                   LikelihoodParts* parts = nullptr) const;

  // Penalty weight per rad² (or mm²) outside the limits.
  static constexpr double kLimitPenalty = 1e4;

 private:
  Projector projector_;
  LikelihoodModel likelihood_;
};

// The NM objective over a full 26-D state, for one thread.
class HandObjective : public Objective {
 public:
  HandObjective(const HandEvaluator& evaluator, const Observation& obs)
      : evaluator_(evaluator), obs_(obs) {}
  int dim() const override { return kStateDim; }
  double evaluate(const double* x) override { return evaluator_.objective(obs_, x, ws_); }

 private:
  const HandEvaluator& evaluator_;
  const Observation& obs_;
  ProjectedHand ws_;
};

}  // namespace handtrack
