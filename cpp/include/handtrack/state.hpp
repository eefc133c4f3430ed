// The state vector of a right hand, x = (g, θ) — see DESIGN.md.
//
//   x[0:3]   global rotation of the hand frame, axis-angle (rad), camera frame
//   x[3:6]   position of the wrist in the camera frame (mm)
//   x[6:26]  θ, 20 finger angles (rad), four per digit, digits in the order
//            thumb, index, middle, ring, pinky:
//              thumb:  CMC flexion, CMC abduction, MCP flexion, IP flexion
//              finger: MCP flexion, MCP abduction, PIP flexion, DIP flexion
//
// Hand frame (origin at the wrist): +x radial (towards the thumb), +y distal
// (wrist towards the middle-finger MCP), +z palmar (out of the palm).
// Flexion is positive towards the palm; abduction is positive away from the
// middle finger (index and middle: radial, ring and pinky: ulnar; thumb:
// away from the palm plane's radial edge, see hand_model.cpp).
#pragma once

#include <array>
#include <string>

namespace handtrack {

constexpr int kNumGlobalDofs = 6;
constexpr int kNumFingerDofs = 20;
constexpr int kStateDim = kNumGlobalDofs + kNumFingerDofs;  // 26
constexpr int kNumDigits = 5;                               // thumb, index, middle, ring, pinky
constexpr int kDofsPerDigit = 4;
constexpr int kBonesPerDigit = 3;
constexpr int kNumKeypoints = 21;  // MediaPipe order

// Index of the first finger angle inside the full state.
constexpr int kFingerOffset = kNumGlobalDofs;

// Names of the 26 state entries, in order (units in the suffix).
const std::array<std::string, kStateDim>& dof_names();
// Anatomical limits of each state entry (rad for angles, mm for translation).
const std::array<double, kStateDim>& dof_lower();
const std::array<double, kStateDim>& dof_upper();
// The 21 keypoint names in MediaPipe order.
const std::array<std::string, kNumKeypoints>& keypoint_names();

}  // namespace handtrack
