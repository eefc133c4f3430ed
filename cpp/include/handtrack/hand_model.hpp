// The kinematic hand model: a tree of truncated cylinders on a palm slab.
//
// Following pinocchio's split, `HandModel` is immutable (dimensions, limits)
// and `HandPose` is the mutable result of forward kinematics for one state.
// All lengths in mm; the state layout is in state.hpp.
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "handtrack/solid.hpp"
#include "handtrack/state.hpp"
#include "handtrack/types.hpp"

namespace handtrack {

constexpr int kNumPhalanges = kNumDigits * kBonesPerDigit;  // 15
constexpr int kNumSolids = 1 + kNumPhalanges;               // palm + phalanges
constexpr int kPalmSolid = 0;
// Solid of bone b (0 = from the digit's base) of digit d.
constexpr int phalanx_solid(int digit, int bone) { return 1 + kBonesPerDigit * digit + bone; }
// Keypoint at joint j (0 = base: thumb CMC or finger MCP, 3 = tip) of digit d.
constexpr int digit_keypoint(int digit, int joint) { return 1 + 4 * digit + joint; }

// Dimensions of one hand, in the hand frame (see state.hpp), mm.
struct HandShape {
  // Base joint of each digit: thumb CMC, then index, middle, ring, pinky MCP. (5, 3)
  Eigen::Matrix<double, kNumDigits, 3, Eigen::RowMajor> base_mm;
  // Bone lengths from the base joint outwards, per digit. (5, 3)
  Eigen::Matrix<double, kNumDigits, 3, Eigen::RowMajor> length_mm;
  // Radius of each phalanx frustum at its proximal and distal end, solids
  // order (digit-major). (15, 2)
  Eigen::Matrix<double, kNumPhalanges, 2, Eigen::RowMajor> radius_mm;
  double palm_thickness_mm = 24;
  double wrist_width_mm = 56;

  // A hand of average proportions scaled to `hand_length_mm` (wrist to the
  // middle fingertip, fingers straight). Valid for 80..400 mm.
  static HandShape from_hand_length(double hand_length_mm = 185.0);
  // Wrist to middle fingertip with straight fingers (mm).
  double hand_length_mm() const;
  // Throws std::invalid_argument naming the first implausible dimension.
  void validate() const;
};

// Forward kinematics result for one state: camera frame, mm.
struct HandPose {
  std::array<Eigen::Vector3d, kNumKeypoints> keypoints;  // MediaPipe order
  std::array<Solid, kNumSolids> solids;
  // Orientation of each phalanx (its local y along the bone), camera frame.
  std::array<Eigen::Matrix3d, kNumPhalanges> bone_rotation;
  Eigen::Matrix3d hand_rotation;  // hand frame -> camera frame
};

class HandModel {
 public:
  explicit HandModel(const HandShape& shape = HandShape::from_hand_length());

  const HandShape& shape() const { return shape_; }
  // Parent solid of each solid (-1 for the palm).
  static const std::array<int, kNumSolids>& solid_parent();
  // Rest orientation of the thumb's base frame inside the hand frame.
  static const Eigen::Matrix3d& thumb_rest_rotation();

  // Forward kinematics of one state (26 values, state.hpp layout).
  void forward(const double* state, HandPose& pose) const;
  // Keypoints only; `out` holds 21 x 3 doubles (camera frame, mm).
  void keypoints(const double* state, double* out) const;
  // Batched: states (N, 26) -> keypoints (N, 63), threads over N.
  RowMatrixXd keypoints(const ConstRowMatrixRef& states) const;

  // Throws std::invalid_argument unless every entry is finite and the
  // translation puts the wrist in front of the camera.
  static void check_state(const double* state, const char* argument = "state");

 private:
  HandShape shape_;
};

// Rotation matrix of an axis-angle vector (rad).
Eigen::Matrix3d rotation_from_axis_angle(const Eigen::Vector3d& r);
// Inverse of rotation_from_axis_angle: angle in [0, pi].
Eigen::Vector3d axis_angle_from_rotation(const Eigen::Matrix3d& R);

}  // namespace handtrack
