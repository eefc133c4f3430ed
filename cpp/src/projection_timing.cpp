#include <algorithm>
#include <chrono>
#include <limits>
#include <string>

#include "handtrack/error.hpp"
#include "handtrack/projection.hpp"

namespace handtrack {

ProjectionStageTimes time_projection_stages(const Projector& projector, const double* states, int n,
                                            int rounds) {
  require(n >= 1, "states", "at least one state", std::to_string(n));
  require(rounds >= 1, "rounds", ">= 1", std::to_string(rounds));
  using clock = std::chrono::steady_clock;
  const auto us = [](clock::time_point a, clock::time_point b) {
    return std::chrono::duration<double, std::micro>(b - a).count();
  };
  ProjectedHand ws;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  ProjectionStageTimes best{kInf, kInf, kInf, kInf};
  for (int r = 0; r < rounds; ++r) {
    ProjectionStageTimes sum;
    for (int i = 0; i < n; ++i) {
      // The steps of Projector::project, each timed (a clock read is ~20 ns).
      const auto t0 = clock::now();
      projector.model().forward(states + size_t(i) * kStateDim, ws.pose);
      const auto t1 = clock::now();
      projector.compute_outlines(ws);
      const auto t2 = clock::now();
      projector.compute_edge_samples(ws);
      const auto t3 = clock::now();
      projector.compute_silhouette(ws);
      const auto t4 = clock::now();
      sum.forward_us += us(t0, t1);
      sum.outlines_us += us(t1, t2);
      sum.edge_samples_us += us(t2, t3);
      sum.silhouette_us += us(t3, t4);
    }
    best.forward_us = std::min(best.forward_us, sum.forward_us / n);
    best.outlines_us = std::min(best.outlines_us, sum.outlines_us / n);
    best.edge_samples_us = std::min(best.edge_samples_us, sum.edge_samples_us / n);
    best.silhouette_us = std::min(best.silhouette_us, sum.silhouette_us / n);
  }
  return best;
}

}  // namespace handtrack
