// What projection hands to the likelihood: edge samples on the projected
// outline and the model silhouette as row spans. Both in image pixels
// (x right, y down, origin at the centre of the top-left pixel).
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "handtrack/error.hpp"

namespace handtrack {

// One of the K edge samples x_k of the paper (Sec. 5).
struct EdgeSample {
  float x_px = 0, y_px = 0;  // position on the projected outline
  float nx = 0, ny = 0;      // unit outward normal (image plane)
  float depth_mm = 0;        // camera-frame z of the 3D point it comes from
  int16_t solid = 0;         // index of the solid whose outline it lies on
  bool visible = true;       // false: hidden behind a nearer solid
};

// A process-wide counter, distinct on every call (thread-safe): the ids of
// Projector, LikelihoodModel and Observation that key the caches below.
inline uint64_t new_instance_id() {
  static std::atomic<uint64_t> next{1};
  return next++;
}

// The edge term's Σ_m C exp(...) (p_k - 1, Sec. 5) of the first sums.size()
// samples, remembered between evaluations whose samples there are the same
// (those of the solids projection reuses, SolidCache); NaN: not computed yet.
// Valid for one observation and one likelihood model (their id()s).
struct EdgeSumMemo {
  uint64_t observation = 0, model = 0;
  std::vector<double> sums;
};

// Pixels [x_begin, x_end) of row y belong to the silhouette. A silhouette is a
// list of spans sorted by (y, x_begin), non-overlapping, clipped to the image.
struct RowSpan {
  int y = 0;
  int x_begin = 0;
  int x_end = 0;
};

using EdgeSamples = std::vector<EdgeSample>;
using Silhouette = std::vector<RowSpan>;
// The most rows a silhouette may skip between sampled ones
// (ProjectionConfig::silhouette_row_step, the likelihood's row_step).
constexpr int kMaxSilhouetteRowStep = 8;
// Throws std::invalid_argument naming `name` unless 1 <= step <= kMaxSilhouetteRowStep.
inline void require_row_step(int step, const std::string& name) {
  require(step >= 1 && step <= kMaxSilhouetteRowStep, name, "an integer in [1, 8]",
          std::to_string(step));
}

}  // namespace handtrack
