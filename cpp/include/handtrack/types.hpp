// Shared array aliases. Row-major aliases are explicit (never
// EIGEN_DEFAULT_TO_ROW_MAJOR) so that numpy's C order maps without copies.
#pragma once

#include <Eigen/Core>

namespace handtrack {

using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixXf = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixXi = Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Read-only views of the caller's memory (numpy arrays, C order).
using ConstRowMatrixRef = Eigen::Ref<const RowMatrixXd>;
using ConstVectorRef = Eigen::Ref<const Eigen::VectorXd>;

}  // namespace handtrack
