#include "handtrack/camera.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "handtrack/error.hpp"

namespace handtrack {

Camera::Camera(int width_px, int height_px, double fx_px, double fy_px, double cx_px, double cy_px)
    : width(width_px), height(height_px), fx(fx_px), fy(fy_px), cx(cx_px), cy(cy_px) {
  validate();
}

void Camera::validate() const {
  require(width > 0 && width <= 16384, "width", "1..16384 px", std::to_string(width));
  require(height > 0 && height <= 16384, "height", "1..16384 px", std::to_string(height));
  require(std::isfinite(fx) && fx > 0, "fx", "a positive focal length in px", std::to_string(fx));
  require(std::isfinite(fy) && fy > 0, "fy", "a positive focal length in px", std::to_string(fy));
  require(std::isfinite(cx), "cx", "a finite principal point", std::to_string(cx));
  require(std::isfinite(cy), "cy", "a finite principal point", std::to_string(cy));
}

RowMatrixXd Camera::project_points(const ConstRowMatrixRef& points_mm) const {
  require(points_mm.cols() == 3, "points", "shape (N, 3)",
          "(" + std::to_string(points_mm.rows()) + ", " + std::to_string(points_mm.cols()) + ")");
  RowMatrixXd out(points_mm.rows(), 2);
  for (Eigen::Index i = 0; i < points_mm.rows(); ++i) {
    const Eigen::Vector3d p = points_mm.row(i).transpose();
    if (p.z() > 0)
      out.row(i) = project(p).transpose();
    else
      out.row(i).setConstant(std::numeric_limits<double>::infinity());
  }
  return out;
}

}  // namespace handtrack
