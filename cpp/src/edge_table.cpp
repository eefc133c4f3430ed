#include "handtrack/edge_table.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "handtrack/error.hpp"

namespace handtrack {
namespace {

constexpr double kPi = 3.14159265358979323846;

}  // namespace

EdgeTableKey EdgeTableKey::of(const LikelihoodConfig& c) {
  EdgeTableKey k;
  k.directions = c.edge_table_directions;
  k.search_px = c.search_px;
  k.sigma_e_px = c.sigma_e_px;
  k.q = c.q;
  k.lambda_per_px = c.lambda_per_px;
  k.orientation_gating = c.orientation_gating;
  k.orientation_tolerance_rad = c.orientation_tolerance_rad;
  return k;
}

bool EdgeTableKey::operator==(const EdgeTableKey& o) const {
  return directions == o.directions && search_px == o.search_px && sigma_e_px == o.sigma_e_px &&
         q == o.q && lambda_per_px == o.lambda_per_px &&
         orientation_gating == o.orientation_gating &&
         orientation_tolerance_rad == o.orientation_tolerance_rad;
}

EdgeTable::EdgeTable(const Observation& obs, const LikelihoodModel& model)
    : key_(EdgeTableKey::of(model.config())),
      edges_id_(obs.edges_id),
      directions_(model.config().edge_table_directions),
      cols_(obs.edges_padded.cols),
      rows_(obs.edges_padded.rows),
      pad_(obs.pad_px),
      angle_scale_(directions_ / kPi) {
  const LikelihoodConfig& c = model.config();
  require(directions_ >= 1, "edge_table_directions", ">= 1 for an edge table",
          std::to_string(directions_));
  // Beyond the padded grid no search reaches an edge, so the table is 0
  // there; that needs the padding to be wider than the window.
  require(pad_ > c.search_px, "observation pad_px",
          "> search_px = " + std::to_string(c.search_px) + " for an edge table",
          std::to_string(pad_));
  require(obs.edges_padded.type() == CV_8UC1 && obs.edges_padded.isContinuous() &&
              obs.grad_unit_padded.type() == CV_32FC2 && obs.grad_unit_padded.isContinuous() &&
              obs.grad_unit_padded.size() == obs.edges_padded.size(),
          "observation", "continuous padded edge (CV_8U) and gradient (CV_32FC2) maps alike",
          "other maps");
  const int W = c.search_px, steps = 2 * W + 1;
  const double* w = model.step_weights();
  const double cos_tol = model.cos_tolerance();
  const size_t plane = size_t(rows_) * size_t(cols_);
  planes_.assign(size_t(directions_) * plane, 0.0f);

  // Scatter rather than gather: T_d(p) = Σ_t w_t E_d(p + o_t), so every edge
  // pixel q adds w_t to p = q - o_t. Edges are sparse (a few % of pixels),
  // so this touches far fewer cells than a dense gather per pixel.
  // o_t: the step t offset of the exact kernel from a pixel centre, whose
  // rounding floor(t u + 1/2) it repeats.
  std::vector<ptrdiff_t> offsets(size_t(directions_) * size_t(steps));
  std::vector<float> ux(static_cast<size_t>(directions_)), uy(static_cast<size_t>(directions_));
  for (int d = 0; d < directions_; ++d) {
    const double a = d * kPi / directions_;
    ux[size_t(d)] = float(std::cos(a));
    uy[size_t(d)] = float(std::sin(a));
    for (int k = 0; k < steps; ++k) {
      const double t = k - W;
      const ptrdiff_t dx = ptrdiff_t(std::floor(t * double(ux[size_t(d)]) + 0.5));
      const ptrdiff_t dy = ptrdiff_t(std::floor(t * double(uy[size_t(d)]) + 0.5));
      offsets[size_t(d * steps + k)] = dy * cols_ + dx;
    }
  }
  const uint8_t* edge = obs.edges_padded.ptr<uint8_t>();
  const float* grad = obs.grad_unit_padded.ptr<float>();
  // Edges lie in the image (the padding is zero), and pad_ > W: every
  // p = q - o_t is in the grid.
  for (int y = pad_; y < pad_ + obs.height; ++y) {
    for (int x = pad_; x < pad_ + obs.width; ++x) {
      const ptrdiff_t q = ptrdiff_t(y) * cols_ + x;
      if (!edge[q]) continue;
      const double gx = grad[2 * q], gy = grad[2 * q + 1];
      for (int d = 0; d < directions_; ++d) {
        // The exact kernel's gate, with the direction for the normal.
        if (c.orientation_gating && std::abs(gx * ux[size_t(d)] + gy * uy[size_t(d)]) < cos_tol)
          continue;
        float* t = planes_.data() + size_t(d) * plane;
        const ptrdiff_t* o = offsets.data() + size_t(d * steps);
        for (int k = 0; k < steps; ++k) t[q - o[k]] += float(w[k]);
      }
    }
  }
}

double EdgeTable::at(int d, int x, int y) const {
  const int px = x + pad_, py = y + pad_;
  if (d < 0 || d >= directions_ || px < 0 || px >= cols_ || py < 0 || py >= rows_) return 0.0;
  return planes_[(size_t(d) * rows_ + size_t(py)) * cols_ + size_t(px)];
}

std::shared_ptr<const EdgeTable> edge_table(const Observation& obs, const LikelihoodModel& model) {
  const EdgeTableKey key = EdgeTableKey::of(model.config());
  if (obs.id == 0 || !obs.edge_tables) return std::make_shared<const EdgeTable>(obs, model);
  EdgeTableCache& cache = *obs.edge_tables;
  // Built under the lock: the threads of one batch wait for the first one's
  // table instead of each building their own.
  std::lock_guard<std::mutex> lock(cache.mutex);
  for (const auto& t : cache.tables)
    if (t->key() == key) return t;
  cache.tables.push_back(std::make_shared<const EdgeTable>(obs, model));
  return cache.tables.back();
}

}  // namespace handtrack
