#include "handtrack/state.hpp"

#include <cmath>

namespace handtrack {
namespace {
constexpr double kDeg = M_PI / 180.0;
}

const std::array<std::string, kStateDim>& dof_names() {
  static const std::array<std::string, kStateDim> names = {
      "global_rx_rad",  "global_ry_rad",   "global_rz_rad",   "global_tx_mm",   "global_ty_mm",
      "global_tz_mm",   "thumb_cmc_flex",  "thumb_cmc_abd",   "thumb_mcp_flex", "thumb_ip_flex",
      "index_mcp_flex", "index_mcp_abd",   "index_pip_flex",  "index_dip_flex", "middle_mcp_flex",
      "middle_mcp_abd", "middle_pip_flex", "middle_dip_flex", "ring_mcp_flex",  "ring_mcp_abd",
      "ring_pip_flex",  "ring_dip_flex",   "pinky_mcp_flex",  "pinky_mcp_abd",  "pinky_pip_flex",
      "pinky_dip_flex"};
  return names;
}

// Anatomical ranges (degrees) after Cobos et al. 2008 and Lee & Kunii 1995,
// widened where real CyberGlove recordings (../shared/data, 0.5-99.5
// percentiles) go beyond them: glove calibration gain makes MCP flexion read
// up to ~110 deg, the thumb CMC and IP read wide, the pinky spreads far.
const std::array<double, kStateDim>& dof_lower() {
  static const std::array<double, kStateDim> lower = {
      -2 * M_PI,  -2 * M_PI,  -2 * M_PI,  -5000.0,    -5000.0,
      1.0,        -60 * kDeg, -40 * kDeg, -35 * kDeg, -45 * kDeg,  // thumb
      -40 * kDeg, -25 * kDeg, -20 * kDeg, -20 * kDeg,              // index
      -40 * kDeg, -25 * kDeg, -20 * kDeg, -20 * kDeg,              // middle
      -40 * kDeg, -25 * kDeg, -20 * kDeg, -20 * kDeg,              // ring
      -40 * kDeg, -45 * kDeg, -20 * kDeg, -20 * kDeg};             // pinky
  return lower;
}

const std::array<double, kStateDim>& dof_upper() {
  static const std::array<double, kStateDim> upper = {
      2 * M_PI,   2 * M_PI,  2 * M_PI,   5000.0,     5000.0,
      20000.0,    80 * kDeg, 60 * kDeg,  90 * kDeg,  100 * kDeg,  // thumb
      110 * kDeg, 35 * kDeg, 130 * kDeg, 100 * kDeg,              // index
      110 * kDeg, 35 * kDeg, 130 * kDeg, 100 * kDeg,              // middle
      110 * kDeg, 35 * kDeg, 130 * kDeg, 100 * kDeg,              // ring
      110 * kDeg, 60 * kDeg, 130 * kDeg, 100 * kDeg};             // pinky
  return upper;
}

const std::array<std::string, kNumKeypoints>& keypoint_names() {
  static const std::array<std::string, kNumKeypoints> names = {"WRIST",
                                                               "THUMB_CMC",
                                                               "THUMB_MCP",
                                                               "THUMB_IP",
                                                               "THUMB_TIP",
                                                               "INDEX_FINGER_MCP",
                                                               "INDEX_FINGER_PIP",
                                                               "INDEX_FINGER_DIP",
                                                               "INDEX_FINGER_TIP",
                                                               "MIDDLE_FINGER_MCP",
                                                               "MIDDLE_FINGER_PIP",
                                                               "MIDDLE_FINGER_DIP",
                                                               "MIDDLE_FINGER_TIP",
                                                               "RING_FINGER_MCP",
                                                               "RING_FINGER_PIP",
                                                               "RING_FINGER_DIP",
                                                               "RING_FINGER_TIP",
                                                               "PINKY_MCP",
                                                               "PINKY_PIP",
                                                               "PINKY_DIP",
                                                               "PINKY_TIP"};
  return names;
}

}  // namespace handtrack
