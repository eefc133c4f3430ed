// Pinhole camera, OpenCV convention: x right, y down, z forward; pixel
// centres at integer coordinates. Lens distortion is not modelled: a camera
// with non-zero distortion is refused (undistort the frames first).
#pragma once

#include <Eigen/Core>

#include "handtrack/types.hpp"

namespace handtrack {

struct Camera {
  int width = 0, height = 0;              // px
  double fx = 0, fy = 0, cx = 0, cy = 0;  // px

  Camera() = default;
  Camera(int width_px, int height_px, double fx_px, double fy_px, double cx_px, double cy_px);

  // Camera frame (mm) -> pixels. Points at or behind the camera give inf.
  Eigen::Vector2d project(const Eigen::Vector3d& p_mm) const {
    return {fx * p_mm.x() / p_mm.z() + cx, fy * p_mm.y() / p_mm.z() + cy};
  }
  // Viewing ray through pixel (u, v), scaled so that its z is 1.
  Eigen::Vector3d ray(double u_px, double v_px) const {
    return {(u_px - cx) / fx, (v_px - cy) / fy, 1.0};
  }
  // Batched: points (N, 3) -> pixels (N, 2).
  RowMatrixXd project_points(const ConstRowMatrixRef& points_mm) const;

  // Throws std::invalid_argument naming the bad field.
  void validate() const;
};

}  // namespace handtrack
