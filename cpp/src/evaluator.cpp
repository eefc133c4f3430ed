#include "handtrack/evaluator.hpp"

#include <omp.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

#include "handtrack/edge_table.hpp"
#include "handtrack/error.hpp"

namespace handtrack {

HandEvaluator::HandEvaluator(const Projector& projector, const LikelihoodConfig& config)
    : projector_(projector), likelihood_(config) {}

LikelihoodParts HandEvaluator::evaluate(const Observation& obs, const double* state,
                                        ProjectedHand& ws) const {
  projector_.project(state, ws);
  EdgeSumMemo* memo = nullptr;
  if ((ws.any_reused() || ws.any_recording()) && obs.id != 0) {
    // A reused solid's samples are the same as at the last call, so are their
    // edge sums on the same observation and model; every other solid's are
    // forgotten (NaN), computed, and remembered for the next call.
    memo = &ws.edge_sums;
    const size_t k = ws.samples.size();
    if (memo->observation != obs.id || memo->model != likelihood_.id() || memo->sums.size() != k) {
      memo->observation = obs.id;
      memo->model = likelihood_.id();
      memo->sums.assign(k, std::numeric_limits<double>::quiet_NaN());
    } else {
      size_t first = 0;
      for (int si = 0; si < kNumSolids; ++si) {
        const size_t n = size_t(projector_.samples_per_solid()[size_t(si)]);
        if (!ws.reused[size_t(si)])
          std::fill_n(memo->sums.begin() + std::ptrdiff_t(first), n,
                      std::numeric_limits<double>::quiet_NaN());
        first += n;
      }
    }
  }
  const EdgeTable* table = nullptr;
  if (likelihood_.config().edge_table_directions > 0) {
    const std::shared_ptr<const EdgeTable>& t = ws.edge_table;
    if (!t || obs.id == 0 || t->edges_id() != obs.edges_id ||
        !(t->key() == EdgeTableKey::of(likelihood_.config())))
      ws.edge_table = edge_table(obs, likelihood_);
    table = ws.edge_table.get();
  }
  return likelihood_parts(obs, ws.samples.data(), int(ws.samples.size()), ws.silhouette.data(),
                          int(ws.silhouette.size()), likelihood_, memo,
                          projector_.config().silhouette_row_step, table);
}

double HandEvaluator::objective(const Observation& obs, const double* state, ProjectedHand& ws,
                                LikelihoodParts* parts) const {
  std::array<double, kStateDim> x;
  double penalty = 0;
  for (int i = 0; i < kStateDim; ++i) {
    x[i] = std::clamp(state[i], dof_lower()[i], dof_upper()[i]);
    const double d = state[i] - x[i];
    penalty += d * d;
  }
  if (!std::isfinite(penalty)) return std::numeric_limits<double>::infinity();
  const LikelihoodParts p = evaluate(obs, x.data(), ws);
  if (parts) *parts = p;
  return -p.log_likelihood + kLimitPenalty * penalty;
}

Eigen::VectorXd HandEvaluator::log_likelihood(const Observation& obs,
                                              const ConstRowMatrixRef& states,
                                              int num_threads) const {
  require(states.cols() == kStateDim, "states", "shape (N, 26)",
          "(" + std::to_string(states.rows()) + ", " + std::to_string(states.cols()) + ")");
  require(obs.width == projector_.camera().width && obs.height == projector_.camera().height,
          "observation",
          "the camera's size " + std::to_string(projector_.camera().width) + "x" +
              std::to_string(projector_.camera().height),
          std::to_string(obs.width) + "x" + std::to_string(obs.height));
  for (Eigen::Index i = 0; i < states.rows(); ++i)
    HandModel::check_state(states.row(i).data(), "states");
  Eigen::VectorXd out(states.rows());
  // The edge table, if any, is built here, where an error can still be thrown.
  const std::shared_ptr<const EdgeTable> table =
      likelihood_.config().edge_table_directions > 0 ? edge_table(obs, likelihood_) : nullptr;
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads) if (states.rows() > 8)
  {
    ProjectedHand ws;
    ws.edge_table = table;
#pragma omp for schedule(dynamic, 16)
    for (Eigen::Index i = 0; i < states.rows(); ++i)
      out[i] = evaluate(obs, states.row(i).data(), ws).log_likelihood;
  }
  return out;
}

}  // namespace handtrack
