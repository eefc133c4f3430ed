// The observation model of Sec. 5: an edge term per projected edge sample and
// a silhouette term from the XOR of observed foreground and model silhouette,
// combined in log space (Eq. 5). The kernels read a prepared Observation and
// a prepared LikelihoodModel and are safe to call from many threads at once.
// They do not allocate or throw, except to build the frame's edge table on
// first use when the model asks for one (edge_table_directions > 0).
#pragma once

#include <array>
#include <cstdint>
#include <opencv2/core.hpp>

#include "handtrack/image_cues.hpp"
#include "handtrack/samples.hpp"

namespace handtrack {

class EdgeTable;  // edge_table.hpp

constexpr int kMaxSearchPx = 64;  // largest search half-window W
constexpr int kMaxEdgeTableDirections = 64;

// All parameters of the likelihood. Defaults: σ_e, q, λ give an edge found
// exactly on a sample a log-weight of log(1 + 39.9) ≈ 3.7; σ_s puts an XOR
// of half the observed foreground area at -200, the same order as the edge
// term of K ≈ 200 samples, so neither term swamps the other.
struct LikelihoodConfig {
  // Sec. 5 edge term: p_k = 1 + 1/(√(2π) σ_e q λ) Σ_m exp(-(z_m - x_k)² / 2σ_e²).
  double sigma_e_px = 2.0;      // σ_e, edge localisation noise along the normal
  double q = 0.1;               // probability that the true edge is not detected
  double lambda_per_px = 0.05;  // λ, density of clutter edges along the normal
  int search_px = 10;           // W: search x_k + s n_k for integer s in [-W, W]
  // δ: where the edge is expected, inside the outline: the search runs from
  // x_k - δ n_k (n_k outward). Canny on a shaded limb marks the steepest
  // gradient, which lies inside the occluding contour (the rim is dark and
  // the image blurred); δ = 0 is the paper's model. Beyond the paper.
  double edge_inset_px = 0.0;
  // If set, an edge pixel counts only where the image gradient is parallel to
  // the sample normal within the tolerance (either sign: the contrast of a
  // hand against its background can go either way).
  bool orientation_gating = false;
  double orientation_tolerance_rad = 0.5235987755982988;  // 30°
  // D > 0: evaluate the edge term from a per-frame table (edge_table.hpp) of
  // the search's sum at every pixel centre for D normal directions over 180°,
  // interpolated at each sample, instead of searching 2W + 1 pixels per
  // sample. 0: the search itself, at the sample's exact position and normal.
  // Beyond the paper; at most kMaxEdgeTableDirections.
  int edge_table_directions = 0;

  // Sec. 5 silhouette term: log p_s = -(A / σ_s)² / 2 with A the XOR area.
  // silhouette_relative: A = A_xor / max(|F|, silhouette_min_area_px), the
  // XOR as a fraction of the observed foreground area |F| — a per-frame
  // constant, so within a frame this is exactly the paper's form with
  // σ_s' = σ_s |F| px, while σ_s stays meaningful across hand sizes.
  // (Dividing by the model's area instead would reward larger hypotheses.)
  // Otherwise A = A_xor in pixels and σ_s is in pixels.
  // silhouette_linear: log p_s = -A / σ_s instead (every XOR pixel costs the
  // same, as in a per-pixel Bernoulli model; beyond the paper). Under the
  // square the cost of one more pixel grows with A, so clutter that no pose
  // can cover makes every pixel near the hand dearer.
  // Observation::reference_area_px, if set, replaces |F| in the relative A.
  double sigma_s = 0.025;
  bool silhouette_linear = false;
  bool silhouette_relative = true;
  double silhouette_min_area_px = 100.0;
  // w: A = |M \ F| + w |F \ M|, the model on background plus w times the
  // foreground the model leaves uncovered; w = 1 is the XOR (the paper).
  // w < 1 trusts the foreground less than the background: skin-coloured
  // clutter adds foreground that no hand pose should be asked to cover.
  // Beyond the paper; measured worse (0.25 and 0.5 shrink the tracked hand:
  // BENCHMARKS.md, Tracker, session 18).
  double silhouette_uncovered_weight = 1.0;

  // log p = edge_weight Σ_k log p_k + silhouette_weight log p_s (1, 1 = Eq. 5).
  double edge_weight = 1.0;
  double silhouette_weight = 1.0;
};

// Throws std::invalid_argument naming the bad field.
void validate(const LikelihoodConfig& config);

// A LikelihoodConfig with its per-call constants precomputed (the Gaussian
// weight of every integer search step, the gating cosine). Build it once per
// configuration and pass it to the kernels.
class LikelihoodModel {
 public:
  explicit LikelihoodModel(const LikelihoodConfig& config);  // validates

  const LikelihoodConfig& config() const { return config_; }
  // C exp(-s² / 2σ_e²) with C = 1/(√(2π) σ_e q λ), at index s + W.
  const double* step_weights() const { return weights_.data(); }
  double cos_tolerance() const { return cos_tolerance_; }
  // Distinct for every model constructed (copies share it: same config).
  uint64_t id() const { return id_; }

 private:
  LikelihoodConfig config_;
  uint64_t id_ = 0;
  std::array<double, 2 * kMaxSearchPx + 1> weights_{};
  double cos_tolerance_ = 0.0;
};

// The two terms of one evaluation, for diagnostics.
struct LikelihoodParts {
  double edge_log = 0.0;        // Σ_k log p_k over visible samples (unweighted)
  double silhouette_log = 0.0;  // log p_s (unweighted)
  int64_t xor_px = 0;           // A_xor
  int64_t model_area_px = 0;    // |M|
  int visible_samples = 0;
  double log_likelihood = 0.0;  // edge_weight edge_log + silhouette_weight silhouette_log
  double objective() const { return -log_likelihood; }  // f(x) of Eq. 5 in log space
};

// ---- Edge term (Sec. 5) ----
//
// For each visible sample, the pixels round(x_k + s n_k), s = -W..W (nearest
// pixel, n_k as given — unit length expected), are looked up in the edge map;
// an edge pixel found at step s contributes C exp(-s² / 2σ_e²): the distance
// z_m - x_k is measured along the normal, as the paper's 1-D search implies.
// Diagonal normals can visit one pixel at two consecutive steps; it then
// counts twice, as a sampled line integral would. Pixels outside the image
// hold no edge, so a sample whose search line misses the image has p_k = 1
// (log 0) — "no edge found", neutral. Non-finite positions are treated alike.
// Hidden samples (visible == false) are skipped.

// Σ_k log p_k over the visible samples.
double edge_log_likelihood(const Observation& obs, const EdgeSample* samples, int count,
                           const LikelihoodModel& model);
// log p_k of every sample (0 for hidden ones) into out[0..count).
void edge_log_terms(const Observation& obs, const EdgeSample* samples, int count,
                    const LikelihoodModel& model, double* out);

// ---- Silhouette term (Sec. 5) ----

// Σ (x_end - x_begin): |M| for a valid silhouette.
int64_t silhouette_area(const RowSpan* spans, int count) noexcept;
// |F xor M| = |F| + |M| - 2 |F ∩ M|, |F ∩ M| from the foreground's per-row
// prefix sums: O(1) per span. Spans are clipped to the image here as well
// (the contract already requires it); they must not overlap.
// row_step > 1 (at most kMaxSilhouetteRowStep): only the rows y % row_step
// == 0 are counted (spans on other rows are ignored), and the count times
// row_step estimates the whole XOR (ProjectionConfig::silhouette_row_step).
// Throws std::invalid_argument on a row_step out of range.
int64_t xor_count(const Observation& obs, const RowSpan* spans, int count, int row_step = 1);
// log p_s = -(A / σ_s)² / 2 (or -A / σ_s) for a given XOR area and model area
// |M| (see LikelihoodConfig: A is the XOR unless silhouette_uncovered_weight != 1).
double silhouette_log_from_xor(const Observation& obs, int64_t xor_px, int64_t model_px,
                               const LikelihoodModel& model) noexcept;
double silhouette_log_likelihood(const Observation& obs, const RowSpan* spans, int count,
                                 const LikelihoodModel& model, int row_step = 1);

// ---- Both (Eq. 5, log space) ----

LikelihoodParts likelihood_parts(const Observation& obs, const EdgeSample* samples,
                                 int sample_count, const RowSpan* spans, int span_count,
                                 const LikelihoodModel& model);
// The same, taking the edge sums of the first memo->sums.size() samples from
// `memo` where known and recording them there where not (same result; the
// caller keeps the memo valid for obs, model and those samples), and the XOR
// from every row_step-th row (as xor_count; row_step in [1, 8], unchecked).
// `table`, if given, is the observation's edge table for this model (the
// caller's copy of edge_table(obs, model)); ignored if the model asks for none.
LikelihoodParts likelihood_parts(const Observation& obs, const EdgeSample* samples,
                                 int sample_count, const RowSpan* spans, int span_count,
                                 const LikelihoodModel& model, EdgeSumMemo* memo, int row_step = 1,
                                 const EdgeTable* table = nullptr);
// log p(z | x) = edge_weight Σ_k log p_k + silhouette_weight log p_s.
double log_likelihood(const Observation& obs, const EdgeSample* samples, int sample_count,
                      const RowSpan* spans, int span_count, const LikelihoodModel& model);
// f(x) = -log p(z | x): Eq. 5 in log space (NM compares values only, so
// minimising -log p is the same search as minimising -p).
inline double objective(const Observation& obs, const EdgeSample* samples, int sample_count,
                        const RowSpan* spans, int span_count, const LikelihoodModel& model) {
  return -log_likelihood(obs, samples, sample_count, spans, span_count, model);
}

// Convenience overloads on a config: they validate (may throw) and rebuild
// the step weights on every call (2W + 1 exp, no heap). Prefer the model.
double edge_log_likelihood(const Observation& obs, const EdgeSample* samples, int count,
                           const LikelihoodConfig& config);
double log_likelihood(const Observation& obs, const EdgeSample* samples, int sample_count,
                      const RowSpan* spans, int span_count, const LikelihoodConfig& config);

// ---- Helpers for tests and bindings (these allocate / throw) ----

// The silhouette of a mask (nonzero = inside) as sorted row spans.
Silhouette spans_from_mask(const cv::Mat& mask);
// Throws std::invalid_argument unless spans are sorted by (y, x_begin),
// non-overlapping, with 0 <= x_begin <= x_end <= width and 0 <= y < height.
void validate_silhouette(const RowSpan* spans, int count, int width, int height);

}  // namespace handtrack
