// Bindings: state layout, HandShape, HandModel.
#include "common.hpp"
#include "handtrack/hand_model.hpp"

namespace handtrack::bindings {

void bind_hand_model(py::module_& m) {
  m.attr("STATE_DIM") = kStateDim;
  m.attr("NUM_GLOBAL_DOFS") = kNumGlobalDofs;
  m.attr("NUM_FINGER_DOFS") = kNumFingerDofs;
  m.attr("NUM_KEYPOINTS") = kNumKeypoints;
  m.attr("NUM_SOLIDS") = kNumSolids;
  m.attr("DOF_NAMES") = py::cast(std::vector<std::string>(dof_names().begin(), dof_names().end()));
  m.attr("KEYPOINT_NAMES") =
      py::cast(std::vector<std::string>(keypoint_names().begin(), keypoint_names().end()));
  m.attr("DOF_LOWER") = py::cast(std::vector<double>(dof_lower().begin(), dof_lower().end()));
  m.attr("DOF_UPPER") = py::cast(std::vector<double>(dof_upper().begin(), dof_upper().end()));
  m.attr("SOLID_PARENT") = py::cast(
      std::vector<int>(HandModel::solid_parent().begin(), HandModel::solid_parent().end()));
  m.attr("THUMB_REST_ROTATION") = Eigen::Matrix3d(HandModel::thumb_rest_rotation());

  py::class_<HandShape>(m, "HandShape", "Dimensions of one hand in the hand frame (mm).")
      .def(py::init([](double L) { return HandShape::from_hand_length(L); }),
           py::arg("hand_length_mm") = 185.0,
           "Average proportions scaled to the wrist-to-middle-fingertip length.")
      .def_readwrite("base_mm", &HandShape::base_mm,
                     "(5, 3) thumb CMC and index..pinky MCP in the hand frame")
      .def_readwrite("length_mm", &HandShape::length_mm, "(5, 3) bone lengths from the base out")
      .def_readwrite("radius_mm", &HandShape::radius_mm,
                     "(15, 2) proximal and distal radius of each phalanx")
      .def_readwrite("palm_thickness_mm", &HandShape::palm_thickness_mm)
      .def_readwrite("wrist_width_mm", &HandShape::wrist_width_mm)
      .def_property_readonly("hand_length_mm", &HandShape::hand_length_mm)
      .def("validate", &HandShape::validate)
      .def("copy", [](const HandShape& s) { return HandShape(s); })
      .def(py::pickle(
          [](const HandShape& s) {
            return py::make_tuple(s.base_mm, s.length_mm, s.radius_mm, s.palm_thickness_mm,
                                  s.wrist_width_mm);
          },
          [](const py::tuple& t) {
            HandShape s;
            s.base_mm = t[0].cast<decltype(s.base_mm)>();
            s.length_mm = t[1].cast<decltype(s.length_mm)>();
            s.radius_mm = t[2].cast<decltype(s.radius_mm)>();
            s.palm_thickness_mm = t[3].cast<double>();
            s.wrist_width_mm = t[4].cast<double>();
            return s;
          }));

  py::class_<HandModel>(m, "HandModel", "Immutable kinematic hand model (right hand).")
      .def(py::init<const HandShape&>(), py::arg("shape") = HandShape::from_hand_length())
      .def_property_readonly("shape", &HandModel::shape)
      .def(
          "keypoints_flat",
          [](const HandModel& model, const py::object& states) {
            auto arr = as_rows(states, kStateDim, "states");
            auto view = rows_view(arr);
            RowMatrixXd out;
            {
              py::gil_scoped_release release;
              out = model.keypoints(view);
            }
            return out;
          },
          py::arg("states"), "states (N, 26) -> keypoints (N, 63), camera frame mm")
      .def(
          "solids",
          [](const HandModel& model, const py::object& state) {
            auto arr = as_rows(state, kStateDim, "state");
            if (arr.shape(0) != 1)
              throw py::value_error("state: expected one state of shape (26,)");
            HandModel::check_state(arr.data(), "state");
            HandPose pose;
            model.forward(arr.data(), pose);
            RowMatrixXd axis(kNumPhalanges, 6), radii(kNumPhalanges, 2), corners(8, 3);
            for (int i = 0; i < kNumPhalanges; ++i) {
              const Solid& s = pose.solids[i + 1];
              axis.row(i) << s.a.transpose(), s.b.transpose();
              radii.row(i) << s.ra, s.rb;
            }
            for (int c = 0; c < 8; ++c) corners.row(c) = pose.solids[0].corners[c].transpose();
            py::dict d;
            d["frustum_ends_mm"] = axis;
            d["frustum_radii_mm"] = radii;
            d["palm_corners_mm"] = corners;
            return d;
          },
          py::arg("state"),
          "Placement of every solid for one state: frustum_ends_mm (15, 6) = proximal and "
          "distal axis end, frustum_radii_mm (15, 2), palm_corners_mm (8, 3); camera frame.");
}

}  // namespace handtrack::bindings
