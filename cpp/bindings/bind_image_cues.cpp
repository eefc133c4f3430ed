// Python bindings of image_cues.hpp: CueConfig, SkinModel,
// BackgroundSubtractor, Observation. Conversion and GIL handling only.
#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "common.hpp"
#include "handtrack/image_cues.hpp"

namespace handtrack::bindings {
namespace {

// A uint8 (H, W) view of a mask; bool arrays are reinterpreted as uint8
// without a copy. `holder` keeps the viewed array alive.
cv::Mat mask_view(const py::array& obj, const char* name, py::array& holder) {
  holder = obj;
  if (obj.dtype().kind() == 'b') holder = obj.attr("view")("uint8");
  return image_view(holder, name, 1);
}

// A float32 (H, W) view; other float dtypes are converted (copy), shape checked.
cv::Mat float_view(const py::handle& obj, const char* name, py::array_t<float>& holder) {
  py::array raw = py::array::ensure(obj);
  if (!raw || (raw.dtype().kind() != 'f' && raw.dtype().kind() != 'i'))
    throw py::value_error(std::string(name) + ": expected a float array");
  holder = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(raw);
  if (holder.ndim() != 2 || holder.shape(0) == 0 || holder.shape(1) == 0)
    throw py::value_error(std::string(name) + ": expected a non-empty 2-D array, got shape " +
                          shape_str(raw));
  return cv::Mat(int(holder.shape(0)), int(holder.shape(1)), CV_32F, holder.mutable_data());
}

py::array_t<float> float_mat_to_array(const cv::Mat& m) {
  CV_Assert(m.type() == CV_32FC1);
  py::array_t<float> out({m.rows, m.cols});
  m.copyTo(cv::Mat(m.rows, m.cols, CV_32F, out.mutable_data()));
  return out;
}

}  // namespace

void bind_image_cues(py::module_& m) {
  // ---- CueConfig ----
  py::class_<CueConfig> cue(m, "CueConfig",
                            "Per-frame image processing parameters (see image_cues.hpp). "
                            "CueConfig(**fields) sets any subset.");
  static const std::vector<std::string> cue_fields = {"blur_sigma_px",
                                                      "canny_low",
                                                      "canny_high",
                                                      "sobel_aperture",
                                                      "canny_l2",
                                                      "morph_kernel_px",
                                                      "morph_open_iterations",
                                                      "morph_close_iterations",
                                                      "skin_threshold_llr",
                                                      "search_pad_px"};
  cue.def(py::init([](const py::kwargs& kw) { return from_kwargs<CueConfig>(kw, cue_fields); }))
      .def_readwrite("blur_sigma_px", &CueConfig::blur_sigma_px,
                     "Gaussian blur before Sobel/Canny (px); 0 disables")
      .def_readwrite("canny_low", &CueConfig::canny_low, "Canny low threshold on |grad I|")
      .def_readwrite("canny_high", &CueConfig::canny_high, "Canny high threshold on |grad I|")
      .def_readwrite("sobel_aperture", &CueConfig::sobel_aperture, "Sobel aperture: 3, 5 or 7")
      .def_readwrite("canny_l2", &CueConfig::canny_l2, "L2 gradient norm (else L1)")
      .def_readwrite("morph_kernel_px", &CueConfig::morph_kernel_px,
                     "elliptical clean-up kernel diameter (px); 0 disables clean-up")
      .def_readwrite("morph_open_iterations", &CueConfig::morph_open_iterations)
      .def_readwrite("morph_close_iterations", &CueConfig::morph_close_iterations)
      .def_readwrite("skin_threshold_llr", &CueConfig::skin_threshold_llr,
                     "skin if log P(c|skin) - log P(c|bg) exceeds this")
      .def_readwrite("search_pad_px", &CueConfig::search_pad_px,
                     "zero border around the edge map for bounds-check-free searches")
      .def("validate", [](const CueConfig& c) { validate(c); })
      .def("__repr__", [](const py::object& self) { return repr_fields(self, cue_fields); });

  // ---- SkinModel ----
  py::class_<SkinModel>(m, "SkinModel",
                        "Skin colour as a log-likelihood-ratio table over (Cr, Cb) bins. "
                        "SkinModel() is the built-in default (the Cr 133-173, Cb 77-127 box).")
      .def(py::init<int>(), py::arg("bins") = 32)
      .def_static(
          "from_table",
          [](const py::handle& table) {
            py::array_t<float> holder;
            const cv::Mat t = float_view(table, "table", holder);
            return SkinModel::from_table(t);
          },
          py::arg("table"), "A model from a saved (bins, bins) float32 table.")
      .def(
          "learn",
          [](SkinModel& self, const py::array& bgr, const py::array& mask,
             const std::optional<py::array>& valid, double smoothing_bins, double prior_weight) {
            py::array mask_holder, valid_holder;
            const cv::Mat image = image_view(bgr, "bgr", 3);
            const cv::Mat m01 = mask_view(mask, "mask", mask_holder);
            const cv::Mat v = valid ? mask_view(*valid, "valid", valid_holder) : cv::Mat();
            py::gil_scoped_release release;
            self.learn(image, m01, v, smoothing_bins, prior_weight);
          },
          py::arg("bgr"), py::arg("mask"), py::arg("valid") = py::none(),
          py::arg("smoothing_bins") = 1.0, py::arg("prior_weight") = 0.05,
          "Learn from a BGR image: mask != 0 is skin, == 0 background; valid == 0 ignored.")
      .def(
          "classify",
          [](const SkinModel& self, const py::array& bgr, const CueConfig& config) {
            const cv::Mat image = image_view(bgr, "bgr", 3);
            cv::Mat mask;
            {
              py::gil_scoped_release release;
              mask = self.classify(image, config);
            }
            return mat_to_array(mask);
          },
          py::arg("bgr"), py::arg("config") = CueConfig(),
          "0/1 uint8 skin mask (H, W), cleaned up with the config's morphology.")
      .def(
          "log_likelihood_ratio",
          [](const SkinModel& self, const py::array& bgr) {
            const cv::Mat image = image_view(bgr, "bgr", 3);
            cv::Mat llr;
            {
              py::gil_scoped_release release;
              llr = self.log_likelihood_ratio(image);
            }
            return float_mat_to_array(llr);
          },
          py::arg("bgr"), "Per-pixel log P(c|skin) - log P(c|bg), float32 (H, W).")
      .def_property_readonly(
          "table", [](const SkinModel& self) { return float_mat_to_array(self.table()); },
          "(bins, bins) float32, row = Cr bin, column = Cb bin (a copy)")
      .def_property_readonly("bins", &SkinModel::bins);

  // ---- BackgroundSubtractor ----
  py::class_<BackgroundSubtractor>(m, "BackgroundSubtractor",
                                   "Foreground by background subtraction: a fixed background "
                                   "image, or OpenCV MOG2 fed frame by frame.")
      .def_static(
          "from_image",
          [](const py::array& background, double threshold) {
            return BackgroundSubtractor::from_image(image_view(background, "background", 3),
                                                    threshold);
          },
          py::arg("background"), py::arg("threshold") = 30.0,
          "Foreground where any channel differs from the background by more than threshold.")
      .def_static("mog2", &BackgroundSubtractor::mog2, py::arg("history") = 200,
                  py::arg("var_threshold") = 16.0, py::arg("detect_shadows") = false,
                  py::arg("learning_rate") = -1.0)
      .def(
          "apply",
          // Stateful (MOG2 updates itself): keeps the GIL so calls stay ordered.
          [](BackgroundSubtractor& self, const py::array& bgr, const CueConfig& config) {
            return mat_to_array(self.apply(image_view(bgr, "bgr", 3), config));
          },
          py::arg("bgr"), py::arg("config") = CueConfig(),
          "0/1 uint8 foreground (H, W) of this frame; MOG2 also learns from it.")
      .def_property_readonly("is_mog2", &BackgroundSubtractor::is_mog2);

  // ---- Observation ----
  py::class_<Observation>(m, "Observation",
                          "Per-frame cues and lookup tables for the likelihood (immutable).")
      .def_static(
          "from_frame",
          [](const py::array& bgr, const std::optional<py::array>& foreground,
             const CueConfig& config, const std::optional<SkinModel>& skin) {
            const cv::Mat image = image_view(bgr, "bgr", 3);
            if (foreground) {
              py::array holder;
              const cv::Mat fg = mask_view(*foreground, "foreground", holder);
              py::gil_scoped_release release;
              return Observation::from_frame(image, fg, config);
            }
            const SkinModel model = skin ? *skin : SkinModel();
            py::gil_scoped_release release;
            return Observation::from_frame(image, model, config);
          },
          py::arg("bgr"), py::arg("foreground") = py::none(), py::arg("config") = CueConfig(),
          py::arg("skin") = py::none(),
          "Edges (blur, Sobel, Canny) from a BGR uint8 frame; foreground as given (nonzero = "
          "foreground) or, if None, classified with `skin` (default: SkinModel()).")
      .def_static(
          "from_maps",
          [](const py::array& edges, const py::array& foreground,
             const std::optional<py::object>& orientation, int pad_px) {
            py::array edge_holder, fg_holder;
            py::array_t<float> orientation_holder;
            const cv::Mat e = mask_view(edges, "edges", edge_holder);
            const cv::Mat fg = mask_view(foreground, "foreground", fg_holder);
            const cv::Mat th = orientation
                                   ? float_view(*orientation, "orientation", orientation_holder)
                                   : cv::Mat();
            py::gil_scoped_release release;
            return Observation::from_maps(e, fg, th, pad_px);
          },
          py::arg("edges"), py::arg("foreground"), py::arg("orientation") = py::none(),
          py::arg("pad_px") = 32,
          "From precomputed maps: edges, foreground (H, W) nonzero = set; orientation (H, W) "
          "gradient direction in radians, read at edge pixels only.")
      .def(
          "with_foreground",
          [](const Observation& self, const py::array& foreground) {
            py::array fg_holder;
            const cv::Mat fg = mask_view(foreground, "foreground", fg_holder);
            py::gil_scoped_release release;
            return self.with_foreground(fg);
          },
          py::arg("foreground"),
          "The same edges, orientation and edge tables (shared) with another foreground "
          "(H, W) nonzero = foreground; reference_area_px 0.")
      .def_readonly("width", &Observation::width)
      .def_readonly("height", &Observation::height)
      .def_readonly("pad_px", &Observation::pad_px)
      .def_readonly("has_orientation", &Observation::has_orientation)
      .def_readonly("foreground_count", &Observation::foreground_count)
      .def_property(
          "reference_area_px", [](const Observation& o) { return o.reference_area_px; },
          [](Observation& o, double v) {
            if (!std::isfinite(v) || v < 0)
              throw py::value_error(
                  "reference_area_px: expected a finite value >= 0 (0 = |F|), got " +
                  std::to_string(v));
            o.reference_area_px = v;
          },
          "area (px) the relative silhouette term divides the XOR by; 0 = the foreground's")
      .def_property_readonly(
          "edges", [](const Observation& o) { return mat_to_array(o.edges()); },
          "0/1 uint8 edge map (H, W) (a copy)")
      .def_property_readonly(
          "foreground", [](const Observation& o) { return mat_to_array(o.foreground); },
          "0/1 uint8 foreground mask (H, W) (a copy)")
      .def_property_readonly(
          "orientation",
          [](const Observation& o) { return float_mat_to_array(o.orientation_rad()); },
          "float32 (H, W) gradient direction atan2(gy, gx) (rad) at edge pixels, 0 elsewhere")
      .def_property_readonly(
          "row_prefix",
          [](const Observation& o) {
            py::array_t<int32_t> out({o.height, o.width + 1});
            std::copy(o.row_prefix.begin(), o.row_prefix.end(), out.mutable_data());
            return out;
          },
          "int32 (H, W + 1) per-row prefix sums of the foreground (a copy)")
      .def("__repr__", [](const Observation& o) {
        return "Observation(width=" + std::to_string(o.width) +
               ", height=" + std::to_string(o.height) +
               ", foreground_count=" + std::to_string(o.foreground_count) +
               ", has_orientation=" + (o.has_orientation ? "True" : "False") + ")";
      });
}

}  // namespace handtrack::bindings
