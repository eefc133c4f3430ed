// Python view of handtrack::FeasibleSpace. Type conversion, shape checks and
// GIL release only.
#include <cmath>
#include <stdexcept>

#include "common.hpp"
#include "handtrack/feasible_space.hpp"

namespace handtrack::bindings {

namespace {

// Samples and queries beyond this make squared distances overflow to inf, and
// FLANN then returns no neighbour at all (the result slots stay unset).
constexpr double kMaxCoordinate = 1e100;

FeasibleIndexParams make_params(const std::string& index, int trees, int checks, int leaf_max_size,
                                int principal_leaf_max_size) {
  FeasibleIndexParams p;
  if (index == "kdtree") {
    p.type = FeasibleIndexParams::Type::kKdTreeSingleExact;
  } else if (index == "randomized") {
    p.type = FeasibleIndexParams::Type::kRandomizedKdTrees;
  } else {
    throw py::value_error("index: expected 'kdtree' or 'randomized', got '" + index + "'");
  }
  p.trees = trees;
  p.checks = checks;
  p.leaf_max_size = leaf_max_size;
  p.principal_leaf_max_size = principal_leaf_max_size;
  return p;
}

// theta as (M, dim) rows, checked (finite, bounded), with k in [1, size].
py::array_t<double, py::array::c_style> query_rows(const FeasibleSpace& fs, const py::handle& theta,
                                                   int k) {
  auto q = as_rows(theta, fs.dim(), "theta");
  require_finite(q, "theta");
  require_bounded(q, "theta", kMaxCoordinate);
  if (k < 1 || k > fs.size())
    throw py::value_error("k: expected 1 <= k <= " + std::to_string(fs.size()) + ", got " +
                          std::to_string(k));
  return q;
}

// (M, k) int64 indices and Euclidean distances, or (M,) / scalar shapes when
// the query was a single row or k is dropped.
py::tuple query(const FeasibleSpace& fs, const py::handle& theta, int k, int num_threads) {
  const bool single = py::array::ensure(theta) && py::array::ensure(theta).ndim() == 1;
  const auto q = query_rows(fs, theta, k);
  const py::ssize_t m = q.shape(0);
  RowMatrixXi idx(m, k);
  RowMatrixXd d2(m, k);
  {
    py::gil_scoped_release release;
    fs.knn_batch(rows_view(q), k, idx, d2, num_threads);
  }
  py::array_t<std::int64_t> out_i({m, py::ssize_t(k)});
  py::array_t<double> out_d({m, py::ssize_t(k)});
  auto oi = out_i.mutable_unchecked<2>();
  auto od = out_d.mutable_unchecked<2>();
  for (py::ssize_t i = 0; i < m; ++i)
    for (int j = 0; j < k; ++j) {
      oi(i, j) = idx(i, j);
      od(i, j) = std::sqrt(d2(i, j));
    }
  if (single) return py::make_tuple(out_i[py::int_(0)], out_d[py::int_(0)]);
  return py::make_tuple(out_i, out_d);
}

}  // namespace

void bind_feasible_space(py::module_& m) {
  py::class_<FeasibleSpace>(m, "FeasibleSpace", R"doc(
Feasible configuration space Psi: recorded finger configurations (N, dim),
usually dim = 20 finger angles in radians (state[6:26]), indexed by a FLANN
kd-tree for the nearest-sample projection [theta]+ (paper Sec. 3.2).

index: "kdtree" (default) -- one kd-tree searched exactly: recall 1.0,
       deterministic, fastest on glove data (BENCHMARKS.md);
       "randomized" -- FLANN randomized kd-trees (trees, checks budget):
       approximate, and the forest is seeded from std::random_device, so
       repeatable runs need save()/load().
Immutable; queries are thread-safe and release the GIL.)doc")
      .def(py::init([](const py::handle& samples, const std::string& index, int trees, int checks,
                       int leaf_max_size, int principal_leaf_max_size) {
             const auto p =
                 make_params(index, trees, checks, leaf_max_size, principal_leaf_max_size);
             py::array raw = py::array::ensure(samples);
             if (!raw || raw.ndim() != 2)
               throw py::value_error("samples: expected a 2-D array (N, dim), got " +
                                     (raw ? shape_str(raw) : std::string("a non-array")));
             if (raw.shape(0) == 0)
               throw py::value_error("samples: expected at least one sample, got shape " +
                                     shape_str(raw));
             auto a = as_rows(raw, raw.shape(1), "samples");
             require_finite(a, "samples");
             require_bounded(a, "samples", kMaxCoordinate);
             py::gil_scoped_release release;
             return FeasibleSpace(rows_view(a), p);
           }),
           py::arg("samples"), py::kw_only(), py::arg("index") = "kdtree", py::arg("trees") = 4,
           py::arg("checks") = 128, py::arg("leaf_max_size") = 10,
           py::arg("principal_leaf_max_size") = FeasibleIndexParams().principal_leaf_max_size)
      .def_property_readonly("dim", &FeasibleSpace::dim)
      .def_property_readonly("size", &FeasibleSpace::size)
      .def("__len__", &FeasibleSpace::size)
      .def_property_readonly(
          "index",
          [](const FeasibleSpace& fs) {
            return fs.params().type == FeasibleIndexParams::Type::kKdTreeSingleExact ? "kdtree"
                                                                                     : "randomized";
          })
      .def_property_readonly("trees", [](const FeasibleSpace& fs) { return fs.params().trees; })
      .def_property_readonly("checks", [](const FeasibleSpace& fs) { return fs.params().checks; })
      .def_property_readonly(
          "principal_leaf_max_size",
          [](const FeasibleSpace& fs) { return fs.params().principal_leaf_max_size; },
          "leaf size of the principal-axes tree that answers k = 1 queries where the nearest "
          "sample is unique (0: none; the answers are the main tree's either way)")
      .def_property_readonly(
          "samples", [](const FeasibleSpace& fs) { return RowMatrixXd(fs.samples()); },
          "Copy of the samples, (N, dim).")
      .def(
          "nearest",
          [](const FeasibleSpace& fs, const py::handle& theta, int num_threads) {
            return query(fs, theta, 1, num_threads)[0].cast<py::array>().attr("reshape")(-1);
          },
          py::arg("theta"), py::kw_only(), py::arg("num_threads") = 0,
          "Index of the nearest sample for each row of theta (M, dim) -> (M,) int64.")
      .def(
          "project",
          [](const FeasibleSpace& fs, const py::handle& theta, int num_threads) {
            const bool single = py::array::ensure(theta) && py::array::ensure(theta).ndim() == 1;
            py::array idx = query(fs, theta, 1, num_threads)[0].cast<py::array>();
            auto flat = py::array_t<std::int64_t>::ensure(idx.attr("reshape")(-1));
            RowMatrixXd out(flat.shape(0), fs.dim());
            for (py::ssize_t i = 0; i < flat.shape(0); ++i)
              out.row(i) = Eigen::Map<const Eigen::RowVectorXd>(fs.sample(flat.at(i)), fs.dim());
            if (single) return py::cast(Eigen::VectorXd(out.row(0).transpose()));
            return py::cast(out);
          },
          py::arg("theta"), py::kw_only(), py::arg("num_threads") = 0,
          "[theta]+: the nearest sample itself for each row, (M, dim) -> (M, dim).")
      .def(
          "knn",
          [](const FeasibleSpace& fs, const py::handle& theta, int k, int num_threads) {
            return query(fs, theta, k, num_threads);
          },
          py::arg("theta"), py::arg("k"), py::kw_only(), py::arg("num_threads") = 0,
          "k nearest samples, nearest first: (indices (M, k) int64, Euclidean distances (M, k)).")
      .def(
          "nearest_set",
          [](const FeasibleSpace& fs, const py::handle& theta, int k, int num_threads) {
            const bool single = py::array::ensure(theta) && py::array::ensure(theta).ndim() == 1;
            const auto q = query_rows(fs, theta, k);
            RowMatrixXi idx(q.shape(0), k);
            {
              py::gil_scoped_release release;
              fs.nearest_set_batch(rows_view(q), k, idx, num_threads);
            }
            Eigen::Matrix<std::int64_t, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> out =
                idx.cast<std::int64_t>();
            if (single) return py::cast(Eigen::Matrix<std::int64_t, Eigen::Dynamic, 1>(out.row(0)));
            return py::cast(out);
          },
          py::arg("theta"), py::arg("k"), py::kw_only(), py::arg("num_threads") = 0,
          R"doc(The k nearest samples of each row as a set: indices (M, k) int64 in
increasing order (not nearest first). Brute force, for large k (thousands);
float32 distances summed in a fixed order, ties at the k-th distance to the
lowest index, so the set is the same on every x86-64 CPU and thread count.)doc")
      .def(
          "save",
          [](const FeasibleSpace& fs, const py::object& path) {
            const std::string p = py::str(py::module_::import("os").attr("fspath")(path));
            py::gil_scoped_release release;
            fs.save(p);
          },
          py::arg("path"), "Write samples and index (a randomized forest is kept exactly).")
      .def_static(
          "load",
          [](const py::object& path) {
            const std::string p = py::str(py::module_::import("os").attr("fspath")(path));
            py::gil_scoped_release release;
            return FeasibleSpace::load(p);
          },
          py::arg("path"), "Read a file written by save().")
      .def("__repr__", [](const FeasibleSpace& fs) {
        return "FeasibleSpace(size=" + std::to_string(fs.size()) +
               ", dim=" + std::to_string(fs.dim()) + ", index='" +
               (fs.params().type == FeasibleIndexParams::Type::kKdTreeSingleExact ? "kdtree"
                                                                                  : "randomized") +
               "')";
      });
}

}  // namespace handtrack::bindings
