#include "handtrack/hand_model.hpp"

#include <Eigen/Geometry>
#include <cmath>
#include <string>

#include "handtrack/error.hpp"

namespace handtrack {
namespace {

Eigen::Matrix3d rot_x(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).toRotationMatrix();
}
Eigen::Matrix3d rot_z(double a) {
  return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// Abduction sign per digit, as a rotation about the local z (palm normal):
// positive abduction moves the digit away from the middle finger. Rz(+a)
// turns +y towards -x (ulnar), so radial-going digits use -a.
constexpr std::array<double, kNumDigits> kAbductionSign = {-1, -1, -1, +1, +1};

}  // namespace

Eigen::Matrix3d rotation_from_axis_angle(const Eigen::Vector3d& r) {
  const double angle = r.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
}

Eigen::Vector3d axis_angle_from_rotation(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

HandShape HandShape::from_hand_length(double hand_length_mm) {
  require(std::isfinite(hand_length_mm) && hand_length_mm >= 80 && hand_length_mm <= 400,
          "hand_length_mm", "a finite length in [80, 400] mm", std::to_string(hand_length_mm));
  const double L = hand_length_mm, s = hand_length_mm / 185.0;
  HandShape h;
  // Proportions of an average adult hand (wrist-to-middle-tip = 1).
  h.base_mm << 0.110 * L, 0.120 * L, 0.050 * L,    // thumb CMC
      0.115 * L, 0.455 * L, 0.0,                   // index MCP
      0.0, 0.475 * L, 0.0,                         // middle MCP (on +y by definition)
      -0.105 * L, 0.450 * L, 0.0,                  // ring MCP
      -0.200 * L, 0.410 * L, 0.0;                  // pinky MCP
  h.length_mm << 0.245 * L, 0.175 * L, 0.150 * L,  // thumb metacarpal, proximal, distal
      0.220 * L, 0.135 * L, 0.110 * L,             // index
      0.245 * L, 0.155 * L, 0.125 * L,             // middle
      0.225 * L, 0.150 * L, 0.115 * L,             // ring
      0.175 * L, 0.100 * L, 0.100 * L;             // pinky
  const double finger[3][2] = {{9.5, 8.5}, {8.5, 7.5}, {7.5, 6.5}};
  const double thumb[3][2] = {{13.0, 11.0}, {10.5, 9.5}, {9.5, 8.5}};
  for (int d = 0; d < kNumDigits; ++d)
    for (int b = 0; b < kBonesPerDigit; ++b)
      for (int e = 0; e < 2; ++e) {
        const double r = d == 0 ? thumb[b][e] : finger[b][e] * (d == 4 ? 0.85 : 1.0);
        h.radius_mm(kBonesPerDigit * d + b, e) = r * s;
      }
  h.palm_thickness_mm = 0.13 * L;
  h.wrist_width_mm = 0.30 * L;
  return h;
}

double HandShape::hand_length_mm() const { return base_mm.row(2).norm() + length_mm.row(2).sum(); }

void HandShape::validate() const {
  auto check = [](double v, double lo, double hi, const std::string& name) {
    require(std::isfinite(v) && v >= lo && v <= hi, name,
            "a value in [" + std::to_string(lo) + ", " + std::to_string(hi) + "] mm",
            std::to_string(v));
  };
  for (int d = 0; d < kNumDigits; ++d)
    for (int k = 0; k < 3; ++k) {
      check(base_mm(d, k), -300, 300, "base_mm[" + std::to_string(d) + "]");
      check(length_mm(d, k), 1, 200, "length_mm[" + std::to_string(d) + "]");
    }
  for (int i = 0; i < kNumPhalanges; ++i)
    for (int e = 0; e < 2; ++e)
      check(radius_mm(i, e), 0.5, 50, "radius_mm[" + std::to_string(i) + "]");
  check(palm_thickness_mm, 1, 100, "palm_thickness_mm");
  check(wrist_width_mm, 5, 200, "wrist_width_mm");
}

HandModel::HandModel(const HandShape& shape) : shape_(shape) { shape_.validate(); }

const std::array<int, kNumSolids>& HandModel::solid_parent() {
  static const std::array<int, kNumSolids> parent = [] {
    std::array<int, kNumSolids> p{};
    p[kPalmSolid] = -1;
    for (int d = 0; d < kNumDigits; ++d)
      for (int b = 0; b < kBonesPerDigit; ++b)
        p[phalanx_solid(d, b)] = b == 0 ? kPalmSolid : phalanx_solid(d, b - 1);
    return p;
  }();
  return parent;
}

const Eigen::Matrix3d& HandModel::thumb_rest_rotation() {
  // Columns: the thumb frame's x (CMC flexion axis), y (along the thumb at
  // rest: radial, distal and a little palmar) and z (the flexion direction,
  // across the palm), expressed in the hand frame.
  static const Eigen::Matrix3d R = [] {
    const Eigen::Vector3d y = Eigen::Vector3d(0.62, 0.72, 0.30).normalized();
    Eigen::Vector3d z(-0.45, 0.10, 0.90);
    z = (z - z.dot(y) * y).normalized();
    Eigen::Matrix3d m;
    m.col(0) = y.cross(z);
    m.col(1) = y;
    m.col(2) = z;
    return m;
  }();
  return R;
}

void HandModel::check_state(const double* state, const char* argument) {
  for (int i = 0; i < kStateDim; ++i)
    if (!std::isfinite(state[i]))
      throw_invalid(std::string(argument) + ": expected finite values, got " +
                    std::to_string(state[i]) + " for " + dof_names()[i]);
  // Finite is not enough: a rotation vector or translation near 1e300 overflows
  // in the rotation (norm^2) or the projection and yields NaN image points.
  constexpr double kMaxGlobal = 1e6;  // rad or mm; the limits are far inside
  for (int i = 0; i < 6; ++i)
    if (!(std::abs(state[i]) <= kMaxGlobal))
      throw_invalid(std::string(argument) + ": expected |" + dof_names()[i] + "| <= 1e6, got " +
                    std::to_string(state[i]));
  if (!(state[5] > dof_lower()[5]))
    throw_invalid(std::string(argument) + ": expected global_tz_mm > " +
                  std::to_string(dof_lower()[5]) + " (hand in front of the camera), got " +
                  std::to_string(state[5]));
}

void HandModel::forward(const double* x, HandPose& pose) const {
  const Eigen::Matrix3d Rg = rotation_from_axis_angle(Eigen::Vector3d(x[0], x[1], x[2]));
  const Eigen::Vector3d t(x[3], x[4], x[5]);
  pose.hand_rotation = Rg;
  pose.keypoints[0] = t;
  const Eigen::Vector3d y_axis = Eigen::Vector3d::UnitY();

  for (int d = 0; d < kNumDigits; ++d) {
    const double* a = x + kFingerOffset + kDofsPerDigit * d;
    Eigen::Vector3d p = Rg * shape_.base_mm.row(d).transpose() + t;
    pose.keypoints[digit_keypoint(d, 0)] = p;
    const Eigen::Matrix3d base = d == 0 ? Eigen::Matrix3d(Rg * thumb_rest_rotation()) : Rg;
    // Base joint: abduction about the palm normal, then flexion about the
    // abducted x axis. Thumb: CMC flex = a[0], abd = a[1]; fingers: MCP.
    Eigen::Matrix3d R = base * rot_z(kAbductionSign[d] * a[1]) * rot_x(a[0]);
    for (int b = 0; b < kBonesPerDigit; ++b) {
      if (b > 0) R = R * rot_x(a[b + 1]);  // PIP/DIP (thumb MCP/IP) flexion
      const Eigen::Vector3d q = p + R * (shape_.length_mm(d, b) * y_axis);
      pose.keypoints[digit_keypoint(d, b + 1)] = q;
      const int si = phalanx_solid(d, b);
      pose.bone_rotation[si - 1] = R;
      Solid& s = pose.solids[si];
      s.kind = Solid::Kind::kFrustum;
      s.a = p;
      s.b = q;
      s.ra = shape_.radius_mm(si - 1, 0);
      s.rb = shape_.radius_mm(si - 1, 1);
      p = q;
    }
  }

  // Palm slab: the quadrilateral wrist-radial, index MCP (radial side),
  // pinky MCP (ulnar side), wrist-ulnar, thickened along the palm normal.
  const double half_w = 0.5 * shape_.wrist_width_mm, half_t = 0.5 * shape_.palm_thickness_mm;
  const Eigen::Vector3d idx = shape_.base_mm.row(1).transpose();
  const Eigen::Vector3d pky = shape_.base_mm.row(4).transpose();
  const std::array<Eigen::Vector3d, 4> quad = {
      Eigen::Vector3d(half_w, 0, 0), Eigen::Vector3d(idx.x() + shape_.radius_mm(3, 0), idx.y(), 0),
      Eigen::Vector3d(pky.x() - shape_.radius_mm(12, 0), pky.y(), 0),
      Eigen::Vector3d(-half_w, 0, 0)};
  Solid& palm = pose.solids[kPalmSolid];
  palm.kind = Solid::Kind::kSlab;
  for (int i = 0; i < 4; ++i) {
    palm.corners[i] = Rg * (quad[i] - half_t * Eigen::Vector3d::UnitZ()) + t;
    palm.corners[4 + i] = Rg * (quad[i] + half_t * Eigen::Vector3d::UnitZ()) + t;
  }
}

void HandModel::keypoints(const double* state, double* out) const {
  HandPose pose;
  forward(state, pose);
  for (int k = 0; k < kNumKeypoints; ++k)
    for (int c = 0; c < 3; ++c) out[3 * k + c] = pose.keypoints[k][c];
}

RowMatrixXd HandModel::keypoints(const ConstRowMatrixRef& states) const {
  require(states.cols() == kStateDim, "states", "shape (N, 26)",
          "(" + std::to_string(states.rows()) + ", " + std::to_string(states.cols()) + ")");
  for (Eigen::Index i = 0; i < states.rows(); ++i) check_state(states.row(i).data(), "states");
  RowMatrixXd out(states.rows(), 3 * kNumKeypoints);
#pragma omp parallel for schedule(static) if (states.rows() > 64)
  for (Eigen::Index i = 0; i < states.rows(); ++i)
    keypoints(states.row(i).data(), out.row(i).data());
  return out;
}

}  // namespace handtrack
