// Small inputs shared by the C++ tests: the 320x240 camera, random masks, and
// the Sec. 5 edge term written out directly.
#pragma once

#include <cmath>
#include <opencv2/core.hpp>
#include <random>

#include "handtrack/camera.hpp"
#include "handtrack/likelihood.hpp"
#include "handtrack/samples.hpp"

namespace handtrack::test_inputs {

// 320x240, f = 300 px, principal point at the image centre.
inline Camera camera() { return Camera(320, 240, 300, 300, 159.5, 119.5); }

// A CV_8U mask with each pixel 1 with probability p, else 0.
inline cv::Mat random_mask(int rows, int cols, double p, std::mt19937& rng) {
  std::bernoulli_distribution on(p);
  cv::Mat m(rows, cols, CV_8U);
  for (int y = 0; y < rows; ++y)
    for (int x = 0; x < cols; ++x) m.at<uint8_t>(y, x) = on(rng) ? 1 : 0;
  return m;
}

// The formula written out with no precomputed table and no padding:
// p_k = 1 + 1/(√(2π) σ q λ) Σ_{s: edge at round(x + s n)} exp(-s² / 2σ²).
inline double direct_log_pk(const cv::Mat& edges, const cv::Mat& theta, const EdgeSample& s,
                            const LikelihoodConfig& c) {
  if (!s.visible) return 0.0;
  const double scale = 1.0 / (std::sqrt(2.0 * M_PI) * c.sigma_e_px * c.q * c.lambda_per_px);
  double sum = 0.0;
  for (int k = -c.search_px; k <= c.search_px; ++k) {
    const double px = double(s.x_px) + k * double(s.nx), py = double(s.y_px) + k * double(s.ny);
    const double ix = std::floor(px + 0.5), iy = std::floor(py + 0.5);
    if (!(ix >= 0 && iy >= 0 && ix < edges.cols && iy < edges.rows)) continue;
    if (!edges.at<uint8_t>(int(iy), int(ix))) continue;
    if (c.orientation_gating) {
      const double t = theta.at<float>(int(iy), int(ix));
      if (std::abs(std::cos(t) * s.nx + std::sin(t) * s.ny) < std::cos(c.orientation_tolerance_rad))
        continue;
    }
    sum += scale * std::exp(-double(k) * k / (2 * c.sigma_e_px * c.sigma_e_px));
  }
  return std::log(1.0 + sum);
}

}  // namespace handtrack::test_inputs
