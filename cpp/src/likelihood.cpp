#include "handtrack/likelihood.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <type_traits>
#include <utility>

#include "handtrack/edge_table.hpp"
#include "handtrack/error.hpp"

namespace handtrack {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Renormalise the running product of p_k before it can overflow; validate()
// keeps every p_k below 1e100, so the product stays below 1e300.
constexpr double kProductLimit = 1e200;
constexpr double kMaxEdgeFactor = 1e100;

// Where the edge kernels read the padded maps (both continuous, same
// geometry): pixel (x, y) of the image is element (y + pad) * cols + x + pad.
struct EdgeView {
  const uint8_t* edge;  // 0/1
  const float* grad;    // (gx, gy) interleaved: element i at grad[2 i]
  int cols;             // padded width
  int width, height, pad;
};

EdgeView edge_view(const Observation& obs) {
  return {obs.edges_padded.ptr<uint8_t>(),
          obs.grad_unit_padded.ptr<float>(),
          obs.edges_padded.cols,
          obs.width,
          obs.height,
          obs.pad_px};
}

constexpr int kMaxSteps = 2 * kMaxSearchPx + 1;

// What the edge search of one call reads besides the sample: the maps, the
// step weights C exp(-s² / 2σ_e²) and the gate; or, if `table` is set, the
// frame's edge table instead (LikelihoodConfig::edge_table_directions).
struct EdgeSearch {
  EdgeView v;
  const double* w;
  int W;
  bool gate;
  double cos_tol, inset;
  const EdgeTable* table;
};

EdgeSearch edge_search(const Observation& obs, const LikelihoodModel& model,
                       const EdgeTable* table) {
  const LikelihoodConfig& c = model.config();
  EdgeSearch e;
  e.table = table;
  e.v = edge_view(obs);
  e.w = model.step_weights();
  e.W = c.search_px;
  e.gate = c.orientation_gating;
  e.cos_tol = model.cos_tolerance();
  e.inset = c.edge_inset_px;
  return e;
}

// Σ_m C exp(-(z_m - x_k)² / 2σ_e²) for one sample (Sec. 5 edge term), i.e.
// p_k - 1. Three passes over the 2W + 1 steps, each cheap: pixel offsets
// (vectorisable), a bit per step that hits an edge (no data-dependent
// branch), then a weight for each hit (typically a few). kW > 0 fixes W at
// compile time, so that both step loops unroll with constant shifts (the
// loops at run-time W cost about twice as many instructions); kW = 0 reads
// e.W. Same arithmetic either way, so the same pixels and the same sum.
template <int kW>
double edge_weight_sum(const EdgeSearch& e, const EdgeSample& s) {
  if (e.table) return e.table->sum(s.x_px - e.inset * s.nx, s.y_px - e.inset * s.ny, s.nx, s.ny);
  const EdgeView& v = e.v;
  const double* w = e.w;
  const int W = kW > 0 ? kW : e.W;
  const double nx = s.nx, ny = s.ny, x = s.x_px - e.inset * nx, y = s.y_px - e.inset * ny;
  const int steps = 2 * W + 1;
  // The weight of step k if the gate lets its edge pixel through, else 0
  // (adding 0 leaves the sum exactly as skipping would).
  auto weight = [&](int k, ptrdiff_t i) {
    if (!e.gate) return w[k];
    return std::abs(v.grad[2 * i] * nx + v.grad[2 * i + 1] * ny) < e.cos_tol ? 0.0 : w[k];
  };
  // Fast path: both ends of the search line round into the padded map, so
  // every step in between does too (rounding is monotone along a line).
  const double lo = -v.pad - 0.5, hi_x = v.width + v.pad - 0.5, hi_y = v.height + v.pad - 0.5;
  const double xa = x - W * nx, xb = x + W * nx, ya = y - W * ny, yb = y + W * ny;
  if (!(xa >= lo && xa < hi_x && xb >= lo && xb < hi_x && ya >= lo && ya < hi_y && yb >= lo &&
        yb < hi_y)) {
    // Slow path (the line leaves the padded map, or non-finite input):
    // bounds-check every step; outside the image there are no edges.
    double sum = 0.0;
    for (int k = 0; k < steps; ++k) {
      const double px = x + (k - W) * nx, py = y + (k - W) * ny;
      if (!(px >= -0.5 && px < v.width - 0.5 && py >= -0.5 && py < v.height - 0.5)) continue;
      const ptrdiff_t i = ptrdiff_t(int(py + 0.5) + v.pad) * v.cols + int(px + 0.5) + v.pad;
      if (v.edge[i]) sum += weight(k, i);
    }
    return sum;
  }
  const double shift = v.pad + 0.5;  // padded coordinates; >= 0, so truncation = floor
  int32_t offset[kMaxSteps];
  for (int k = 0; k < steps; ++k) {
    const double t = k - W;
    offset[k] = int(y + t * ny + shift) * v.cols + int(x + t * nx + shift);
  }
  double sum = 0.0;
  for (int first = 0; first < steps; first += 64) {
    const int n = std::min(64, steps - first);
    uint64_t hits = 0;
    for (int k = 0; k < n; ++k) hits |= uint64_t(v.edge[offset[first + k]]) << k;
    while (hits) {
      const int k = first + __builtin_ctzll(hits);
      hits &= hits - 1;
      sum += weight(k, offset[k]);
    }
  }
  return sum;
}

// Calls f(std::integral_constant<int, kW>{}) with kW = W for W in [1, 16]
// (the default is 10), else kW = 0: the kernel compiled for the window,
// inlined into the loop over the samples.
template <int kW = 16, class F>
auto with_window(int W, F&& f) {
  if constexpr (kW == 0) {
    return f(std::integral_constant<int, 0>{});
  } else {
    if (W == kW) return f(std::integral_constant<int, kW>{});
    return with_window<kW - 1>(W, std::forward<F>(f));
  }
}

struct EdgeTotal {
  double log_sum = 0.0;
  int visible = 0;
};

template <int kW>
EdgeTotal edge_total_w(const EdgeSearch& search, const EdgeSample* samples, int count,
                       EdgeSumMemo* memo) {
  // Σ log p_k as the log of a running product: one log per ~dozens of
  // samples instead of one per sample.
  EdgeTotal total;
  double product = 1.0;
  double* known = memo ? memo->sums.data() : nullptr;
  const int num_known = memo ? int(std::min(memo->sums.size(), size_t(count))) : 0;
  for (int i = 0; i < count; ++i) {
    if (!samples[i].visible) continue;
    ++total.visible;
    double sum;
    if (i < num_known && !std::isnan(known[i])) {
      sum = known[i];
    } else {
      sum = edge_weight_sum<kW>(search, samples[i]);
      if (i < num_known) known[i] = sum;
    }
    product *= 1.0 + sum;
    if (product > kProductLimit) {
      total.log_sum += std::log(product);
      product = 1.0;
    }
  }
  total.log_sum += std::log(product);
  return total;
}

// The model's table for obs if it asks for one: `given` if that is it, else
// the observation's (built on first use). Null for the search itself.
std::shared_ptr<const EdgeTable> table_for(const Observation& obs, const LikelihoodModel& model,
                                           const EdgeTable* given) {
  if (model.config().edge_table_directions == 0) return nullptr;
  if (given) return {std::shared_ptr<const EdgeTable>(), given};  // not owned
  return edge_table(obs, model);
}

EdgeTotal edge_total(const Observation& obs, const EdgeSample* samples, int count,
                     const LikelihoodModel& model, EdgeSumMemo* memo = nullptr,
                     const EdgeTable* table = nullptr) {
  const auto owned = table_for(obs, model, table);
  const EdgeSearch search = edge_search(obs, model, owned.get());
  if (search.table) return edge_total_w<0>(search, samples, count, memo);
  return with_window(search.W, [&](auto w) {
    return edge_total_w<decltype(w)::value>(search, samples, count, memo);
  });
}

void require_finite_positive(double v, const char* name) {
  require(std::isfinite(v) && v > 0, name, "a finite value > 0", std::to_string(v));
}

}  // namespace

void validate(const LikelihoodConfig& c) {
  require_finite_positive(c.sigma_e_px, "sigma_e_px");
  require(std::isfinite(c.q) && c.q > 0 && c.q <= 1, "q", "in (0, 1]", std::to_string(c.q));
  require_finite_positive(c.lambda_per_px, "lambda_per_px");
  require(c.search_px >= 0 && c.search_px <= kMaxSearchPx, "search_px",
          "in [0, " + std::to_string(kMaxSearchPx) + "]", std::to_string(c.search_px));
  require(std::isfinite(c.edge_inset_px) && std::abs(c.edge_inset_px) <= c.search_px,
          "edge_inset_px", "finite, with |edge_inset_px| <= search_px",
          std::to_string(c.edge_inset_px));
  require(std::isfinite(c.orientation_tolerance_rad) && c.orientation_tolerance_rad >= 0 &&
              c.orientation_tolerance_rad <= kPi / 2,
          "orientation_tolerance_rad", "in [0, pi/2]", std::to_string(c.orientation_tolerance_rad));
  require(c.edge_table_directions >= 0 && c.edge_table_directions <= kMaxEdgeTableDirections,
          "edge_table_directions", "in [0, " + std::to_string(kMaxEdgeTableDirections) + "]",
          std::to_string(c.edge_table_directions));
  require_finite_positive(c.sigma_s, "sigma_s");
  require(std::isfinite(c.silhouette_min_area_px) && c.silhouette_min_area_px >= 1,
          "silhouette_min_area_px", ">= 1", std::to_string(c.silhouette_min_area_px));
  require(std::isfinite(c.silhouette_uncovered_weight) && c.silhouette_uncovered_weight >= 0,
          "silhouette_uncovered_weight", "a finite value >= 0",
          std::to_string(c.silhouette_uncovered_weight));
  require(std::isfinite(c.edge_weight) && c.edge_weight >= 0, "edge_weight", "a finite value >= 0",
          std::to_string(c.edge_weight));
  require(std::isfinite(c.silhouette_weight) && c.silhouette_weight >= 0, "silhouette_weight",
          "a finite value >= 0", std::to_string(c.silhouette_weight));
  const double factor = 1.0 / (std::sqrt(2.0 * kPi) * c.sigma_e_px * c.q * c.lambda_per_px);
  require(factor * (2 * c.search_px + 1) <= kMaxEdgeFactor, "sigma_e_px * q * lambda_per_px",
          "large enough that 1/(sqrt(2 pi) sigma_e q lambda) (2W + 1) <= 1e100",
          std::to_string(factor));
}

LikelihoodModel::LikelihoodModel(const LikelihoodConfig& config) : config_(config) {
  validate(config);
  // Sec. 5: 1/(√(2π) σ_e q λ) exp(-s² / 2σ_e²) for each integer step s.
  const double c =
      1.0 / (std::sqrt(2.0 * kPi) * config.sigma_e_px * config.q * config.lambda_per_px);
  const int W = config.search_px;
  for (int s = -W; s <= W; ++s)
    weights_[s + W] = c * std::exp(-double(s) * s / (2.0 * config.sigma_e_px * config.sigma_e_px));
  cos_tolerance_ = std::cos(config.orientation_tolerance_rad);
  id_ = new_instance_id();
}

double edge_log_likelihood(const Observation& obs, const EdgeSample* samples, int count,
                           const LikelihoodModel& model) {
  return edge_total(obs, samples, count, model).log_sum;
}

void edge_log_terms(const Observation& obs, const EdgeSample* samples, int count,
                    const LikelihoodModel& model, double* out) {
  const auto table = table_for(obs, model, nullptr);
  const EdgeSearch search = edge_search(obs, model, table.get());
  with_window(search.W, [&](auto w) {
    for (int i = 0; i < count; ++i)
      out[i] = samples[i].visible
                   ? std::log1p(edge_weight_sum<decltype(w)::value>(search, samples[i]))
                   : 0.0;
  });
}

int64_t silhouette_area(const RowSpan* spans, int count) noexcept {
  int64_t area = 0;
  for (int i = 0; i < count; ++i) area += spans[i].x_end - spans[i].x_begin;
  return area;
}

namespace {
struct XorArea {
  int64_t xor_px = 0, model_px = 0;
};

XorArea xor_area(const Observation& obs, const RowSpan* spans, int count, int row_step) {
  int64_t inside = 0, model = 0;
  for (int i = 0; i < count; ++i) {
    const RowSpan& s = spans[i];
    if (s.y < 0 || s.y >= obs.height) continue;
    if (row_step != 1 && s.y % row_step != 0) continue;
    const int xb = std::max(s.x_begin, 0), xe = std::min(s.x_end, obs.width);
    if (xe <= xb) continue;
    const int32_t* pre = obs.prefix_row(s.y);
    inside += pre[xe] - pre[xb];
    model += xe - xb;
  }
  // |F xor M| = |F| + |M| - 2 |F ∩ M|
  if (row_step == 1) return {obs.foreground_count + model - 2 * inside, model};
  // Every row_step-th row stands for row_step rows: F, M and F ∩ M on the
  // sampled rows, scaled. |F| there from the prefix sums' row totals.
  int64_t foreground = 0;
  for (int y = 0; y < obs.height; y += row_step) foreground += obs.prefix_row(y)[obs.width];
  return {row_step * (foreground + model - 2 * inside), row_step * model};
}

}  // namespace

int64_t xor_count(const Observation& obs, const RowSpan* spans, int count, int row_step) {
  require_row_step(row_step, "row_step");
  return xor_area(obs, spans, count, row_step).xor_px;
}

double silhouette_log_from_xor(const Observation& obs, int64_t xor_px, int64_t model_px,
                               const LikelihoodModel& model) noexcept {
  const LikelihoodConfig& c = model.config();
  double a = double(xor_px);
  if (c.silhouette_uncovered_weight != 1.0) {
    // |F xor M| = |M \ F| + |F \ M| and |M| - |F| = |M \ F| - |F \ M|.
    const int64_t uncovered2 = xor_px - (model_px - obs.foreground_count);  // 2 |F \ M|
    a = 0.5 * double(2 * xor_px - uncovered2) + 0.5 * c.silhouette_uncovered_weight * uncovered2;
  }
  if (c.silhouette_relative)
    a /= obs.reference_area_px > 0
             ? obs.reference_area_px
             : std::max(double(obs.foreground_count), c.silhouette_min_area_px);
  const double r = a / c.sigma_s;
  if (c.silhouette_linear) return -r;
  return -0.5 * r * r;  // log of p_s = exp(-A² / 2σ_s²), Sec. 5
}

double silhouette_log_likelihood(const Observation& obs, const RowSpan* spans, int count,
                                 const LikelihoodModel& model, int row_step) {
  require_row_step(row_step, "row_step");
  const XorArea area = xor_area(obs, spans, count, row_step);
  return silhouette_log_from_xor(obs, area.xor_px, area.model_px, model);
}

LikelihoodParts likelihood_parts(const Observation& obs, const EdgeSample* samples,
                                 int sample_count, const RowSpan* spans, int span_count,
                                 const LikelihoodModel& model) {
  return likelihood_parts(obs, samples, sample_count, spans, span_count, model, nullptr);
}

LikelihoodParts likelihood_parts(const Observation& obs, const EdgeSample* samples,
                                 int sample_count, const RowSpan* spans, int span_count,
                                 const LikelihoodModel& model, EdgeSumMemo* memo, int row_step,
                                 const EdgeTable* table) {
  LikelihoodParts parts;
  const EdgeTotal edge = edge_total(obs, samples, sample_count, model, memo, table);
  const XorArea area = xor_area(obs, spans, span_count, row_step);
  parts.edge_log = edge.log_sum;
  parts.visible_samples = edge.visible;
  parts.xor_px = area.xor_px;
  parts.model_area_px = area.model_px;
  parts.silhouette_log = silhouette_log_from_xor(obs, area.xor_px, area.model_px, model);
  // Eq. 5 in log space: log p = log p_s + Σ_k log p_k (with optional weights).
  parts.log_likelihood = model.config().edge_weight * parts.edge_log +
                         model.config().silhouette_weight * parts.silhouette_log;
  return parts;
}

double log_likelihood(const Observation& obs, const EdgeSample* samples, int sample_count,
                      const RowSpan* spans, int span_count, const LikelihoodModel& model) {
  return likelihood_parts(obs, samples, sample_count, spans, span_count, model).log_likelihood;
}

double edge_log_likelihood(const Observation& obs, const EdgeSample* samples, int count,
                           const LikelihoodConfig& config) {
  return edge_log_likelihood(obs, samples, count, LikelihoodModel(config));
}

double log_likelihood(const Observation& obs, const EdgeSample* samples, int sample_count,
                      const RowSpan* spans, int span_count, const LikelihoodConfig& config) {
  return log_likelihood(obs, samples, sample_count, spans, span_count, LikelihoodModel(config));
}

Silhouette spans_from_mask(const cv::Mat& mask) {
  require(!mask.empty() && mask.type() == CV_8UC1, "mask", "a non-empty uint8 (H, W) mask",
          "type " + std::to_string(mask.type()));
  Silhouette spans;
  for (int y = 0; y < mask.rows; ++y) {
    const uint8_t* row = mask.ptr<uint8_t>(y);
    int x = 0;
    while (x < mask.cols) {
      while (x < mask.cols && !row[x]) ++x;
      if (x == mask.cols) break;
      const int begin = x;
      while (x < mask.cols && row[x]) ++x;
      spans.push_back({y, begin, x});
    }
  }
  return spans;
}

void validate_silhouette(const RowSpan* spans, int count, int width, int height) {
  for (int i = 0; i < count; ++i) {
    const RowSpan& s = spans[i];
    const std::string at = "spans[" + std::to_string(i) + "]";
    const std::string got = "(y=" + std::to_string(s.y) + ", x_begin=" + std::to_string(s.x_begin) +
                            ", x_end=" + std::to_string(s.x_end) + ")";
    require(s.y >= 0 && s.y < height && s.x_begin >= 0 && s.x_begin <= s.x_end && s.x_end <= width,
            at,
            "0 <= y < " + std::to_string(height) +
                " and 0 <= x_begin <= x_end <= " + std::to_string(width),
            got);
    if (i > 0) {
      const RowSpan& p = spans[i - 1];
      require(p.y < s.y || (p.y == s.y && p.x_end <= s.x_begin), at,
              "sorted by (y, x_begin) and not overlapping the previous span", got);
    }
  }
}

}  // namespace handtrack
