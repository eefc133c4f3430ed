// Conversions shared by the binding files: shape/dtype checks that raise
// ValueError naming the argument, and zero-copy views of numpy buffers.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <opencv2/core.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "handtrack/types.hpp"

namespace handtrack::bindings {

namespace py = pybind11;

inline std::string shape_str(const py::array& a) {
  std::ostringstream s;
  s << "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s << (i ? ", " : "") << a.shape(i);
  s << (a.ndim() == 1 ? ",)" : ")");
  return s.str();
}

// A C-contiguous float64 (N, cols) array from any array-like; 1-D input of
// length `cols` is read as one row. Converts dtype (int, float32) but never
// silently accepts the wrong shape. Raises ValueError naming `name`.
inline py::array_t<double, py::array::c_style> as_rows(const py::handle& obj, py::ssize_t cols,
                                                       const char* name) {
  py::array raw = py::array::ensure(obj);
  if (!raw) throw py::value_error(std::string(name) + ": expected an array");
  if (raw.dtype().kind() != 'f' && raw.dtype().kind() != 'i' && raw.dtype().kind() != 'u')
    throw py::value_error(std::string(name) + ": expected a numeric array, got dtype " +
                          std::string(py::str(raw.dtype())));
  auto arr = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(raw);
  if (arr.ndim() == 1) arr = arr.reshape({py::ssize_t(1), arr.shape(0)});
  if (arr.ndim() != 2 || arr.shape(1) != cols) {
    std::ostringstream s;
    s << name << ": expected shape (N, " << cols << ") or (" << cols << ",), got "
      << shape_str(raw);
    throw py::value_error(s.str());
  }
  return arr;
}

// Row-major Eigen view over a C-contiguous 2-D float64 array (no copy).
inline Eigen::Map<const RowMatrixXd> rows_view(const py::array_t<double, py::array::c_style>& a) {
  return {a.data(), a.shape(0), a.shape(1)};
}

// Raises ValueError if any entry is NaN or infinite.
inline void require_finite(const py::array_t<double, py::array::c_style>& a, const char* name) {
  const double* p = a.data();
  for (py::ssize_t i = 0; i < a.size(); ++i)
    if (!std::isfinite(p[i]))
      throw py::value_error(std::string(name) +
                            ": expected finite values, got NaN or inf at flat index " +
                            std::to_string(i));
}

// Raises ValueError if any |entry| exceeds `limit` (or is NaN). For inputs whose
// squared distances must stay finite (FLANN leaves a k-NN result unset, i.e.
// uninitialised, when every distance overflows to inf).
inline void require_bounded(const py::array_t<double, py::array::c_style>& a, const char* name,
                            double limit) {
  const double* p = a.data();
  for (py::ssize_t i = 0; i < a.size(); ++i)
    if (!(std::abs(p[i]) <= limit)) {
      std::ostringstream s;
      s << name << ": expected finite values with |value| <= " << limit << ", got " << p[i]
        << " at flat index " << i;
      throw py::value_error(s.str());
    }
}

// cv::Mat header over a C-contiguous uint8 image (H, W) or (H, W, C); no copy.
// The numpy array must outlive the Mat.
inline cv::Mat image_view(const py::array& obj, const char* name, int channels /*1, 3 or 0=any*/) {
  if (obj.dtype().kind() != 'u' || obj.dtype().itemsize() != 1)
    throw py::value_error(std::string(name) + ": expected dtype uint8, got " +
                          std::string(py::str(obj.dtype())));
  if (!(obj.flags() & py::array::c_style))
    throw py::value_error(std::string(name) +
                          ": expected a C-contiguous array (use np.ascontiguousarray)");
  int c = obj.ndim() == 2 ? 1 : (obj.ndim() == 3 ? int(obj.shape(2)) : -1);
  if (c < 1 || (channels != 0 && c != channels)) {
    std::ostringstream s;
    s << name << ": expected shape (H, W"
      << (channels == 3   ? ", 3)"
          : channels == 1 ? ")"
                          : "[, C])")
      << ", got " << shape_str(obj);
    throw py::value_error(s.str());
  }
  if (obj.shape(0) == 0 || obj.shape(1) == 0)
    throw py::value_error(std::string(name) + ": expected a non-empty image, got " +
                          shape_str(obj));
  return cv::Mat(int(obj.shape(0)), int(obj.shape(1)), CV_8UC(c), const_cast<void*>(obj.data()));
}

// Copies a cv::Mat (uint8, 1 or 3 channels) into a new numpy array.
inline py::array mat_to_array(const cv::Mat& m) {
  CV_Assert(m.depth() == CV_8U);
  std::vector<py::ssize_t> shape = {m.rows, m.cols};
  if (m.channels() > 1) shape.push_back(m.channels());
  py::array_t<uint8_t> out(shape);
  cv::Mat dst(m.rows, m.cols, m.type(), out.mutable_data());
  m.copyTo(dst);
  return out;
}

void bind_hand_model(py::module_& m);
void bind_projection(py::module_& m);
void bind_image_cues(py::module_& m);
void bind_likelihood(py::module_& m);
void bind_feasible_space(py::module_& m);
void bind_nelder_mead(py::module_& m);
void bind_tracker(py::module_& m);

// Config(**fields) for a bound config struct: each keyword sets the attribute of
// that name; a name not in `fields` raises TypeError (as a Python constructor would).
template <class T>
std::unique_ptr<T> from_kwargs(const py::kwargs& kwargs, const std::vector<std::string>& fields) {
  auto value = std::make_unique<T>();
  py::object view = py::cast(value.get(), py::return_value_policy::reference);
  for (auto item : kwargs) {
    const auto key = py::cast<std::string>(item.first);
    if (std::find(fields.begin(), fields.end(), key) == fields.end())
      throw py::type_error("unexpected keyword argument '" + key + "'");
    view.attr(key.c_str()) = item.second;
  }
  return value;
}

// "Name(field=value, ...)" for a config struct's __repr__.
inline std::string repr_fields(const py::object& self, const std::vector<std::string>& fields) {
  std::string s = py::cast<std::string>(self.attr("__class__").attr("__name__")) + "(";
  for (size_t i = 0; i < fields.size(); ++i)
    s += (i ? ", " : "") + fields[i] + "=" +
         py::cast<std::string>(py::repr(self.attr(fields[i].c_str())));
  return s + ")";
}

}  // namespace handtrack::bindings
