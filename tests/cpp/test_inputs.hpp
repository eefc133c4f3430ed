// Small inputs shared by the C++ tests: the 320x240 camera and random masks.
#pragma once

#include <opencv2/core.hpp>
#include <random>

#include "handtrack/camera.hpp"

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

}  // namespace handtrack::test_inputs
