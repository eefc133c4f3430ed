// Python bindings of likelihood.hpp: LikelihoodConfig, LikelihoodParts and
// the per-sample kernels (test- and diagnostics-level; the tracker evaluates
// from C++). Conversion and GIL handling only.
#include <algorithm>
#include <ctime>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common.hpp"
#include "handtrack/edge_table.hpp"
#include "handtrack/likelihood.hpp"

namespace handtrack::bindings {
namespace {

// Edge samples from points (K, 2) px, normals (K, 2) and visible (K,) bool.
EdgeSamples samples_from(const py::handle& points, const py::handle& normals,
                         const std::optional<py::array>& visible) {
  const auto p = as_rows(points, 2, "points");
  const auto n = as_rows(normals, 2, "normals");
  require_finite(p, "points");
  require_finite(n, "normals");
  const py::ssize_t k = p.shape(0);
  if (n.shape(0) != k)
    throw py::value_error("normals: expected " + std::to_string(k) + " rows like points, got " +
                          std::to_string(n.shape(0)));
  std::optional<py::array_t<bool>> vis;
  if (visible) {
    if (visible->dtype().kind() != 'b')
      throw py::value_error("visible: expected dtype bool, got " +
                            std::string(py::str(visible->dtype())));
    vis = py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(*visible);
    if (vis->ndim() != 1 || vis->shape(0) != k)
      throw py::value_error("visible: expected shape (" + std::to_string(k) + ",), got " +
                            shape_str(*visible));
  }
  EdgeSamples out(static_cast<size_t>(k));
  for (py::ssize_t i = 0; i < k; ++i) {
    out[i].x_px = float(p.at(i, 0));
    out[i].y_px = float(p.at(i, 1));
    out[i].nx = float(n.at(i, 0));
    out[i].ny = float(n.at(i, 1));
    out[i].visible = vis ? vis->at(i) : true;
  }
  return out;
}

// A silhouette from a (H, W) uint8/bool mask of the observation's size, or
// from an integer (N, 3) array of (y, x_begin, x_end) rows.
Silhouette silhouette_from(const Observation& obs, const py::array& obj) {
  const char kind = obj.dtype().kind();
  if (kind == 'b' || (kind == 'u' && obj.dtype().itemsize() == 1)) {
    py::array holder = kind == 'b' ? py::array(obj.attr("view")("uint8")) : obj;
    const cv::Mat mask = image_view(holder, "mask_or_spans", 1);
    if (mask.rows != obs.height || mask.cols != obs.width)
      throw py::value_error("mask_or_spans: expected a mask of shape (" +
                            std::to_string(obs.height) + ", " + std::to_string(obs.width) +
                            "), got " + shape_str(obj));
    return spans_from_mask(mask);
  }
  if (kind != 'i' && kind != 'u')
    throw py::value_error("mask_or_spans: expected a uint8/bool mask or integer spans, got dtype " +
                          std::string(py::str(obj.dtype())));
  const auto rows = py::array_t<int64_t, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (rows.ndim() != 2 || rows.shape(1) != 3)
    throw py::value_error("mask_or_spans: expected spans of shape (N, 3), got " + shape_str(obj));
  Silhouette spans(size_t(rows.shape(0)));
  for (py::ssize_t i = 0; i < rows.shape(0); ++i) {
    // Range-check before narrowing: int(2**32 + 5) would silently become 5.
    for (int j = 0; j < 3; ++j)
      if (rows.at(i, j) < std::numeric_limits<int>::min() ||
          rows.at(i, j) > std::numeric_limits<int>::max())
        throw py::value_error("mask_or_spans: span " + std::to_string(i) + " has value " +
                              std::to_string(rows.at(i, j)) + " outside the int range");
    spans[i] = {int(rows.at(i, 0)), int(rows.at(i, 1)), int(rows.at(i, 2))};
  }
  validate_silhouette(spans.data(), int(spans.size()), obs.width, obs.height);
  return spans;
}

template <class F>
double seconds_per_call(int repeats, F&& call) {
  if (repeats < 1) throw py::value_error("repeats: expected >= 1, got " + std::to_string(repeats));
  py::gil_scoped_release release;
  // Thread CPU time: on a shared machine wall time counts other processes.
  const auto now = [] {
    timespec t{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
    return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
  };
  const double t0 = now();
  for (int i = 0; i < repeats; ++i) call();
  return (now() - t0) / repeats;
}

// Keeps the optimiser from discarding a result it never reads.
void keep(double v) { asm volatile("" : : "g"(v) : "memory"); }

}  // namespace

void bind_likelihood(py::module_& m) {
  static const std::vector<std::string> fields = {"sigma_e_px",
                                                  "q",
                                                  "lambda_per_px",
                                                  "search_px",
                                                  "edge_inset_px",
                                                  "orientation_gating",
                                                  "orientation_tolerance_rad",
                                                  "edge_table_directions",
                                                  "sigma_s",
                                                  "silhouette_linear",
                                                  "silhouette_relative",
                                                  "silhouette_min_area_px",
                                                  "silhouette_uncovered_weight",
                                                  "edge_weight",
                                                  "silhouette_weight"};
  py::class_<LikelihoodConfig>(m, "LikelihoodConfig",
                               "Parameters of the Sec. 5 likelihood (see likelihood.hpp for "
                               "defaults and units). LikelihoodConfig(**fields) sets any subset.")
      .def(py::init([](const py::kwargs& kw) { return from_kwargs<LikelihoodConfig>(kw, fields); }))
      .def_readwrite("sigma_e_px", &LikelihoodConfig::sigma_e_px,
                     "sigma_e: edge localisation noise along the normal (px)")
      .def_readwrite("q", &LikelihoodConfig::q, "probability that the true edge is not detected")
      .def_readwrite("lambda_per_px", &LikelihoodConfig::lambda_per_px,
                     "lambda: clutter edge density along the normal (1/px)")
      .def_readwrite("search_px", &LikelihoodConfig::search_px, "W: search half-window (px)")
      .def_readwrite("edge_inset_px", &LikelihoodConfig::edge_inset_px,
                     "delta: the edge is expected delta px inside the outline (beyond the paper)")
      .def_readwrite("orientation_gating", &LikelihoodConfig::orientation_gating,
                     "count an edge only if its gradient is parallel to the normal")
      .def_readwrite("orientation_tolerance_rad", &LikelihoodConfig::orientation_tolerance_rad,
                     "gating tolerance (rad), sign-insensitive")
      .def_readwrite("edge_table_directions", &LikelihoodConfig::edge_table_directions,
                     "D > 0: the edge term from a per-frame table over D normal directions, "
                     "interpolated (beyond the paper); 0: the per-sample search")
      .def_readwrite("sigma_s", &LikelihoodConfig::sigma_s,
                     "silhouette sigma: fraction of |F| if silhouette_relative, else px")
      .def_readwrite("silhouette_linear", &LikelihoodConfig::silhouette_linear,
                     "log p_s = -A / sigma_s instead of -(A / sigma_s)^2 / 2 (beyond the paper)")
      .def_readwrite("silhouette_relative", &LikelihoodConfig::silhouette_relative,
                     "measure the XOR area as a fraction of the observed foreground area")
      .def_readwrite("silhouette_min_area_px", &LikelihoodConfig::silhouette_min_area_px,
                     "floor of |F| in the relative mode (px)")
      .def_readwrite("silhouette_uncovered_weight", &LikelihoodConfig::silhouette_uncovered_weight,
                     "w: A = |M minus F| + w |F minus M| (1 = the XOR; beyond the paper)")
      .def_readwrite("edge_weight", &LikelihoodConfig::edge_weight)
      .def_readwrite("silhouette_weight", &LikelihoodConfig::silhouette_weight)
      .def("validate", [](const LikelihoodConfig& c) { validate(c); })
      .def("__repr__", [](const py::object& self) { return repr_fields(self, fields); });

  py::class_<EdgeTable, std::shared_ptr<EdgeTable>>(
      m, "EdgeTable",
      "The Sec. 5 edge term tabulated for one frame (LikelihoodConfig.edge_table_directions): "
      "the normal search's sum from every pixel centre along each of D directions d pi / D.")
      .def(py::init([](const Observation& obs, const LikelihoodConfig& config) {
             const LikelihoodModel model(config);
             py::gil_scoped_release release;
             return std::make_shared<EdgeTable>(obs, model);
           }),
           py::arg("obs"), py::arg("config"))
      .def_property_readonly("directions", &EdgeTable::directions)
      .def("at", &EdgeTable::at, py::arg("d"), py::arg("x"), py::arg("y"),
           "The search's sum from pixel (x, y) along direction d (0 outside the padded grid).")
      .def("sum", &EdgeTable::sum, py::arg("x_px"), py::arg("y_px"), py::arg("nx"), py::arg("ny"),
           "The sum interpolated at a sample: bilinear in position, linear in direction.");

  py::class_<LikelihoodParts>(m, "LikelihoodParts", "The terms of one likelihood evaluation.")
      .def_readonly("edge_log", &LikelihoodParts::edge_log, "sum_k log p_k (unweighted)")
      .def_readonly("silhouette_log", &LikelihoodParts::silhouette_log, "log p_s (unweighted)")
      .def_readonly("xor_px", &LikelihoodParts::xor_px)
      .def_readonly("model_area_px", &LikelihoodParts::model_area_px)
      .def_readonly("visible_samples", &LikelihoodParts::visible_samples)
      .def_readonly("log_likelihood", &LikelihoodParts::log_likelihood)
      .def_property_readonly("objective", &LikelihoodParts::objective, "f = -log p (Eq. 5)")
      .def("__repr__", [](const LikelihoodParts& p) {
        return "LikelihoodParts(edge_log=" + std::to_string(p.edge_log) +
               ", silhouette_log=" + std::to_string(p.silhouette_log) +
               ", xor_px=" + std::to_string(p.xor_px) +
               ", visible_samples=" + std::to_string(p.visible_samples) +
               ", log_likelihood=" + std::to_string(p.log_likelihood) + ")";
      });

  const auto no_vis = py::none();
  m.def(
      "edge_log_likelihood",
      [](const Observation& obs, const py::handle& points, const py::handle& normals,
         const std::optional<py::array>& visible, const LikelihoodConfig& config) {
        const EdgeSamples s = samples_from(points, normals, visible);
        const LikelihoodModel model(config);
        py::gil_scoped_release release;
        return edge_log_likelihood(obs, s.data(), int(s.size()), model);
      },
      py::arg("obs"), py::arg("points"), py::arg("normals"), py::arg("visible") = no_vis,
      py::arg("config") = LikelihoodConfig(),
      "sum_k log p_k (Sec. 5 edge term) for points (K, 2) px, unit normals (K, 2), visible (K,).");
  m.def(
      "edge_log_terms",
      [](const Observation& obs, const py::handle& points, const py::handle& normals,
         const std::optional<py::array>& visible, const LikelihoodConfig& config) {
        const EdgeSamples s = samples_from(points, normals, visible);
        const LikelihoodModel model(config);
        py::array_t<double> out(py::ssize_t(s.size()));
        double* dst = out.mutable_data();
        py::gil_scoped_release release;
        edge_log_terms(obs, s.data(), int(s.size()), model, dst);
        return out;
      },
      py::arg("obs"), py::arg("points"), py::arg("normals"), py::arg("visible") = no_vis,
      py::arg("config") = LikelihoodConfig(), "log p_k per sample, (K,) float64 (0 if hidden).");
  m.def(
      "xor_count",
      [](const Observation& obs, const py::array& mask_or_spans, int row_step) {
        const Silhouette s = silhouette_from(obs, mask_or_spans);
        return xor_count(obs, s.data(), int(s.size()), row_step);
      },
      py::arg("obs"), py::arg("mask_or_spans"), py::arg("row_step") = 1,
      "|F xor M| for a model mask (H, W) or spans (N, 3) of (y, x_begin, x_end); row_step > 1: "
      "row_step x the XOR on the rows y % row_step == 0 (an estimate of the whole).");
  m.def(
      "silhouette_log_likelihood",
      [](const Observation& obs, const py::array& mask_or_spans, const LikelihoodConfig& config,
         int row_step) {
        const Silhouette s = silhouette_from(obs, mask_or_spans);
        return silhouette_log_likelihood(obs, s.data(), int(s.size()), LikelihoodModel(config),
                                         row_step);
      },
      py::arg("obs"), py::arg("mask_or_spans"), py::arg("config") = LikelihoodConfig(),
      py::arg("row_step") = 1);
  m.def(
      "likelihood_parts",
      [](const Observation& obs, const py::handle& points, const py::handle& normals,
         const std::optional<py::array>& visible, const py::array& mask_or_spans,
         const LikelihoodConfig& config) {
        const EdgeSamples s = samples_from(points, normals, visible);
        const Silhouette sil = silhouette_from(obs, mask_or_spans);
        const LikelihoodModel model(config);
        py::gil_scoped_release release;
        return likelihood_parts(obs, s.data(), int(s.size()), sil.data(), int(sil.size()), model);
      },
      py::arg("obs"), py::arg("points"), py::arg("normals"), py::arg("visible"),
      py::arg("mask_or_spans"), py::arg("config") = LikelihoodConfig(),
      "Both terms and log p = edge_weight sum_k log p_k + silhouette_weight log p_s (Eq. 5).");
  m.def(
      "spans_from_mask",
      [](const py::array& mask) {
        py::array holder =
            mask.dtype().kind() == 'b' ? py::array(mask.attr("view")("uint8")) : mask;
        const Silhouette s = spans_from_mask(image_view(holder, "mask", 1));
        py::array_t<int32_t> out({py::ssize_t(s.size()), py::ssize_t(3)});
        for (size_t i = 0; i < s.size(); ++i) {
          out.mutable_at(i, 0) = s[i].y;
          out.mutable_at(i, 1) = s[i].x_begin;
          out.mutable_at(i, 2) = s[i].x_end;
        }
        return out;
      },
      py::arg("mask"), "Row spans (N, 3) int32 of (y, x_begin, x_end) of a mask's nonzero pixels.");

  // Timing loops for bench/likelihood_kernels.py: the kernel called `repeats`
  // times from C++, thread CPU seconds per call.
  m.def(
      "_time_edge_log_likelihood",
      [](const Observation& obs, const py::handle& points, const py::handle& normals,
         const LikelihoodConfig& config, int repeats) {
        const EdgeSamples s = samples_from(points, normals, std::nullopt);
        const LikelihoodModel model(config);
        return seconds_per_call(
            repeats, [&] { keep(edge_log_likelihood(obs, s.data(), int(s.size()), model)); });
      },
      py::arg("obs"), py::arg("points"), py::arg("normals"), py::arg("config"), py::arg("repeats"));
  m.def(
      "_time_xor_count",
      [](const Observation& obs, const py::array& mask_or_spans, int repeats) {
        const Silhouette sil = silhouette_from(obs, mask_or_spans);
        return seconds_per_call(repeats,
                                [&] { keep(double(xor_count(obs, sil.data(), int(sil.size())))); });
      },
      py::arg("obs"), py::arg("mask_or_spans"), py::arg("repeats"));
}

}  // namespace handtrack::bindings
