// The edge term of Sec. 5 tabulated once per frame: for each of D normal
// directions and every pixel, the sum the normal search would find from that
// pixel's centre. An evaluation then interpolates the table at its samples
// (bilinear in position, linear in direction) instead of searching 2W + 1
// pixels per sample. Beyond the paper: a grid discretisation of the same
// formula, selected by LikelihoodConfig::edge_table_directions.
#pragma once

#include <cmath>
#include <cstdint>
#include <memory>
#include <vector>

#include "handtrack/image_cues.hpp"
#include "handtrack/likelihood.hpp"
#include "handtrack/samples.hpp"

namespace handtrack {

// What a table depends on besides the observation: the edge fields of a
// LikelihoodConfig that enter the sum (not the inset, applied at lookup, nor
// the silhouette fields). Models that agree here share one table.
struct EdgeTableKey {
  int directions = 0, search_px = 0;
  double sigma_e_px = 0, q = 0, lambda_per_px = 0;
  bool orientation_gating = false;
  double orientation_tolerance_rad = 0;
  static EdgeTableKey of(const LikelihoodConfig& config);
  bool operator==(const EdgeTableKey& o) const;
};

class EdgeTable {
 public:
  // Builds the D planes over the observation's padded grid (D x the padded
  // map's pixels, float32). Direction d is the unit vector at angle d π / D
  // (image x right, y down); a normal and its opposite share a plane (the
  // window and the gate are symmetric). Requires config.edge_table_directions
  // >= 1 (throws std::invalid_argument otherwise).
  EdgeTable(const Observation& obs, const LikelihoodModel& model);

  const EdgeTableKey& key() const { return key_; }
  uint64_t edges_id() const { return edges_id_; }  // Observation::edges_id it was built from
  int directions() const { return directions_; }

  // Σ_m C exp(-s_m² / 2σ_e²) of the normal search from pixel (x, y) (image
  // coordinates) along direction d: exactly the exact kernel's sum (up to
  // float rounding) for a sample at that pixel centre with that normal.
  // Outside the padded grid: 0.
  double at(int d, int x, int y) const;
  // The interpolated sum for a sample at (x_px, y_px) with normal (nx, ny):
  // bilinear over the four pixel centres around it, linear between the two
  // directions either side of the normal's angle.
  inline double sum(double x_px, double y_px, double nx, double ny) const;

 private:
  EdgeTableKey key_;
  uint64_t edges_id_ = 0;
  int directions_ = 0, cols_ = 0, rows_ = 0, pad_ = 0;
  double angle_scale_ = 0;     // D / π: directions per radian
  std::vector<float> planes_;  // directions_ x rows_ x cols_
};

namespace detail {
// atan(r) for r in [0, 1], |error| < 4e-6 rad, exact at r = 0 and r = 1 (so
// continuous across octants): a minimax odd polynomial scaled to hit π/4.
// std::atan2 would cost as much as the lookups it serves.
inline double atan_unit(double r) {
  const double r2 = r * r;
  return r * (0.99997938 +
              r2 * (-0.33262417 +
                    r2 * (0.19354387 + r2 * (-0.11643312 + r2 * (0.05265343 - 0.01172122 * r2)))));
}
}  // namespace detail

double EdgeTable::sum(double x_px, double y_px, double nx, double ny) const {
  // The normal's angle folded into [0, π) (a normal and its opposite share a
  // plane), in units of the directions' spacing π / D.
  if (ny < 0 || (ny == 0 && nx < 0)) nx = -nx, ny = -ny;
  const double ax = std::abs(nx);
  double angle = ax >= ny ? (ax > 0 ? detail::atan_unit(ny / ax) : 0.0)
                          : 1.5707963267948966 - detail::atan_unit(ax / ny);
  if (nx < 0) angle = 3.14159265358979323846 - angle;
  double s = angle * angle_scale_;
  if (!(s >= 0)) s = 0;  // NaN normal: any direction (the position decides)
  int d0 = int(s);
  const double fd = s - d0;
  if (d0 >= directions_) d0 -= directions_;
  const int d1 = d0 + 1 == directions_ ? 0 : d0 + 1;
  // Bilinear over the pixel centres around the sample (padded coordinates).
  const double px = x_px + pad_, py = y_px + pad_;
  if (!(px >= 0 && py >= 0 && px < cols_ - 1 && py < rows_ - 1)) {
    // At the grid's rim, outside it, or non-finite: the search finds nothing
    // there (pad_ > W), so neither does the table.
    return 0.0;
  }
  const int x0 = int(px), y0 = int(py);
  const double fx = px - x0, fy = py - y0;
  const size_t plane = size_t(rows_) * size_t(cols_);
  const size_t i = size_t(y0) * size_t(cols_) + size_t(x0);
  auto bilinear = [&](const float* t) {
    const double top = t[i] + fx * (t[i + 1] - t[i]);
    const double bottom = t[i + cols_] + fx * (t[i + cols_ + 1] - t[i + cols_]);
    return top + fy * (bottom - top);
  };
  const double a = bilinear(planes_.data() + size_t(d0) * plane);
  const double b = bilinear(planes_.data() + size_t(d1) * plane);
  return a + fd * (b - a);
}

// The table of `obs` for `model`, built on first use and kept with the
// observation (copies of an observation share it) so that every model with
// the same EdgeTableKey, and every thread, reads one table. Thread-safe.
// An observation assembled by hand (id 0) gets a fresh table on every call.
std::shared_ptr<const EdgeTable> edge_table(const Observation& obs, const LikelihoodModel& model);

}  // namespace handtrack
