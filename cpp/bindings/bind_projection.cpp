// Bindings: Camera, ProjectionConfig, Projector.
#include <cstdlib>

#include "common.hpp"
#include "handtrack/projection.hpp"

namespace handtrack::bindings {

void bind_projection(py::module_& m) {
  py::class_<Camera>(m, "Camera", "Pinhole camera (OpenCV convention), no distortion.")
      .def(py::init<int, int, double, double, double, double>(), py::arg("width"),
           py::arg("height"), py::arg("fx"), py::arg("fy"), py::arg("cx"), py::arg("cy"))
      .def_readonly("width", &Camera::width)
      .def_readonly("height", &Camera::height)
      .def_readonly("fx", &Camera::fx)
      .def_readonly("fy", &Camera::fy)
      .def_readonly("cx", &Camera::cx)
      .def_readonly("cy", &Camera::cy)
      .def(
          "project_flat",
          [](const Camera& c, const py::object& points) {
            auto arr = as_rows(points, 3, "points");
            return c.project_points(rows_view(arr));
          },
          py::arg("points"), "points (N, 3) camera frame mm -> pixels (N, 2)")
      .def("__repr__", [](const Camera& c) {
        return "Camera(width=" + std::to_string(c.width) + ", height=" + std::to_string(c.height) +
               ", fx=" + std::to_string(c.fx) + ", fy=" + std::to_string(c.fy) +
               ", cx=" + std::to_string(c.cx) + ", cy=" + std::to_string(c.cy) + ")";
      });

  py::class_<ProjectionConfig>(m, "ProjectionConfig")
      .def(py::init<>())
      .def_readwrite("num_samples", &ProjectionConfig::num_samples, "K, edge samples per hand")
      .def_readwrite("circle_points", &ProjectionConfig::circle_points,
                     "points per frustum cap circle (the most, if circle_tolerance_px > 0)")
      .def_readwrite("circle_tolerance_px", &ProjectionConfig::circle_tolerance_px,
                     "> 0: per frustum, the fewest points (a multiple of 4) whose cap polygon "
                     "stays within this many pixels of the circle; 0: always circle_points")
      .def_readwrite("near_mm", &ProjectionConfig::near_mm)
      .def_readwrite("occlusion_tolerance_mm", &ProjectionConfig::occlusion_tolerance_mm)
      .def_readwrite("general_hull", &ProjectionConfig::general_hull,
                     "frustum outlines by the general convex hull of the two cap polygons "
                     "instead of the direct outline from the tangent points (within the cap "
                     "tolerance of it, slower; for tests and benchmarks)")
      .def_readwrite("reuse_solids", &ProjectionConfig::reuse_solids,
                     "reuse a solid's outline, edge samples and silhouette rows between "
                     "evaluations that leave it where it was, as the palm while the global pose "
                     "is held (same result; off to measure it)")
      .def_readwrite("silhouette_row_step", &ProjectionConfig::silhouette_row_step,
                     "the silhouette on rows y % step == 0 only; the evaluator's XOR counts those "
                     "rows times the step (1 = every row, the paper's XOR; 1..8)");

  py::class_<Projector>(m, "Projector", "Projects hand states into the image.")
      .def(py::init<const HandModel&, const Camera&, const ProjectionConfig&>(), py::arg("model"),
           py::arg("camera"), py::arg("config") = ProjectionConfig())
      .def_property_readonly("model", &Projector::model)
      .def_property_readonly("camera", &Projector::camera)
      .def_property_readonly("config", &Projector::config)
      .def_property_readonly("samples_per_solid",
                             [](const Projector& p) {
                               return std::vector<int>(p.samples_per_solid().begin(),
                                                       p.samples_per_solid().end());
                             })
      .def(
          "edge_samples",
          [](const Projector& p, const py::object& states) {
            auto arr = as_rows(states, kStateDim, "states");
            const py::ssize_t n = arr.shape(0), k = p.config().num_samples;
            for (py::ssize_t i = 0; i < n; ++i)
              HandModel::check_state(arr.data() + i * kStateDim, "states");
            py::array_t<double> points({n, k, py::ssize_t(2)}), normals({n, k, py::ssize_t(2)});
            py::array_t<double> depth({n, k});
            py::array_t<bool> visible({n, k});
            py::array_t<int> solid(k);
            double* pp = points.mutable_data();
            double* pn = normals.mutable_data();
            double* pd = depth.mutable_data();
            bool* pv = visible.mutable_data();
            int* ps = solid.mutable_data();
            const double* x = arr.data();
            {
              py::gil_scoped_release release;
#pragma omp parallel
              {
                ProjectedHand ph;
#pragma omp for schedule(static)
                for (py::ssize_t i = 0; i < n; ++i) {
                  p.project(x + i * kStateDim, ph);
                  for (py::ssize_t j = 0; j < k; ++j) {
                    const EdgeSample& e = ph.samples[j];
                    const py::ssize_t o = i * k + j;
                    pp[2 * o] = e.x_px;
                    pp[2 * o + 1] = e.y_px;
                    pn[2 * o] = e.nx;
                    pn[2 * o + 1] = e.ny;
                    pd[o] = e.depth_mm;
                    pv[o] = e.visible;
                    if (i == 0) ps[j] = e.solid;
                  }
                }
              }
            }
            py::dict d;
            d["points_px"] = points;
            d["normals"] = normals;
            d["depth_mm"] = depth;
            d["visible"] = visible;
            d["solid"] = solid;
            return d;
          },
          py::arg("states"),
          "states (N, 26) -> dict: points_px (N, K, 2), normals (N, K, 2), depth_mm (N, K), "
          "visible (N, K) bool, solid (K,) solid index of each sample")
      .def(
          "stage_times",
          [](const Projector& p, const py::object& states, int rounds) {
            auto arr = as_rows(states, kStateDim, "states");
            const py::ssize_t n = arr.shape(0);
            for (py::ssize_t i = 0; i < n; ++i)
              HandModel::check_state(arr.data() + i * kStateDim, "states");
            ProjectionStageTimes t;  // time_projection_stages refuses n < 1
            {
              py::gil_scoped_release release;
              t = time_projection_stages(p, arr.data(), int(n), rounds);
            }
            py::dict d;
            d["forward_us"] = t.forward_us;
            d["outlines_us"] = t.outlines_us;
            d["edge_samples_us"] = t.edge_samples_us;
            d["silhouette_us"] = t.silhouette_us;
            return d;
          },
          py::arg("states"), py::arg("rounds") = 20,
          "states (N, 26) -> dict of microseconds per state for each step of a projection "
          "(forward kinematics, outlines, edge samples with occlusion, silhouette): the best of "
          "`rounds` passes, one thread")
      .def(
          "outlines",
          [](const Projector& p, const py::object& state) {
            auto arr = as_rows(state, kStateDim, "state");
            if (arr.shape(0) != 1)
              throw py::value_error("state: expected one state of shape (26,)");
            HandModel::check_state(arr.data(), "state");
            ProjectedHand ph;
            p.project(arr.data(), ph);
            py::list out;
            for (const Outline& o : ph.outlines) {
              RowMatrixXd poly(o.size, 2);
              for (int i = 0; i < o.size; ++i) poly.row(i) = o.px[i].transpose();
              out.append(poly);
            }
            return out;
          },
          py::arg("state"), "Convex outline polygon (n_i, 2) px of every solid, palm first")
      .def(
          "silhouette",
          [](const Projector& p, const py::object& state, py::object roi) {
            auto arr = as_rows(state, kStateDim, "state");
            if (arr.shape(0) != 1)
              throw py::value_error("state: expected one state of shape (26,)");
            HandModel::check_state(arr.data(), "state");
            int x0 = 0, y0 = 0, w = p.camera().width, h = p.camera().height;
            if (!roi.is_none()) {
              auto r = roi.cast<std::vector<int>>();
              if (r.size() != 4 || r[2] <= 0 || r[3] <= 0 || r[2] > 16384 || r[3] > 16384 ||
                  std::abs(r[0]) > (1 << 24) || std::abs(r[1]) > (1 << 24))
                throw py::value_error(
                    "roi: expected (x, y, width, height) with size 1..16384 px and |x|, |y| <= "
                    "2^24");
              x0 = r[0];
              y0 = r[1];
              w = r[2];
              h = r[3];
            }
            py::array_t<uint8_t> mask({h, w});
            {
              py::gil_scoped_release release;
              ProjectedHand ph;
              p.project(arr.data(), ph);
              Projector::rasterise(ph.silhouette, mask.mutable_data(), x0, y0, w, h, w);
            }
            return mask;
          },
          py::arg("state"), py::arg("roi") = py::none(),
          "Binary silhouette mask (uint8 0/1) of the full frame or of roi=(x, y, w, h)");
}

}  // namespace handtrack::bindings
