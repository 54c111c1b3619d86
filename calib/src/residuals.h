// Residuals of the joint refinement (paper equations 5 to 8), templated for
// Ceres' automatic differentiation. Internal to pthead_calib; tests check
// their Jacobians against numeric differentiation.
#pragma once

#include <ceres/rotation.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <vector>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/kinematics.h"
#include "pthead/calib/rigid.h"

namespace pthead::calib::internal {

// The residuals' sizes and their parameter blocks', in the layout solver.cc
// gives the blocks (Ceres' AutoDiffCostFunction takes them as template
// arguments): every residual below reads its blocks by these offsets.
inline constexpr int kPixelResidual = 2;                 // u and v
inline constexpr int kIntrinsicsBlock = kNumIntrinsics;  // camera_model.h's IntrinsicIndex
// The pinhole model's intrinsics, the block's first four members: a pinhole
// solve gives its residuals a block of these alone, so that automatic
// differentiation carries 6 fewer derivatives through every operation.
inline constexpr int kPinholeBlock = kV0 + 1;
inline constexpr int kRigidBlock = 6;       // rotation vector [0, 3), translation [3, 6)
inline constexpr int kKinematicsBlock = 2;  // axis_skew_rad, axis_offset_m
inline constexpr int kPosePriorResidual = kRigidBlock;  // a correction, member by member
static_assert(kIntrinsicsBlock == kK3 + 1, "the intrinsics block ends with k3");

// out = R(b) p + t(b)
template <typename T>
void Apply(const T* b, const T* p, T* out) {
  ceres::AngleAxisRotatePoint(b, p, out);
  for (int i = 0; i < 3; ++i) out[i] += b[3 + i];
}

// out = R(b)^T (p - t(b))
template <typename T>
void ApplyInverse(const T* b, const T* p, T* out) {
  const T q[3] = {p[0] - b[3], p[1] - b[4], p[2] - b[5]};
  const T minus_r[3] = {-b[0], -b[1], -b[2]};
  ceres::AngleAxisRotatePoint(minus_r, q, out);
}

template <typename T>
void ApplyConstant(const Rigid& M, const T* p, T* out) {
  for (int i = 0; i < 3; ++i) {
    out[i] = T(M.R(i, 0)) * p[0] + T(M.R(i, 1)) * p[1] + T(M.R(i, 2)) * p[2] + T(M.t(i));
  }
}

// The points of one view, each with its measured pixel, in one residual
// block: the chain of transforms from the world to the camera is the same
// for every point of a view, and affine in the point, so it is evaluated
// (with its derivatives) once on the origin and the three unit vectors, and
// each point is then o + x e_x + y e_y + z e_z: a handful of operations a
// point, where the chain took three rotations' worth.
struct ViewPoints {
  std::vector<Eigen::Vector3d> world;
  std::vector<Eigen::Vector2d> observed;
  double inv_sigma = 1.0;
  // The intrinsics past a residual's block (an N < kIntrinsicsBlock block):
  // constants, zero where the model does not estimate them.
  std::array<double, kIntrinsicsBlock> fixed{};

  [[nodiscard]] int num_residuals() const {
    return kPixelResidual * static_cast<int>(world.size());
  }

  // residual[2j, 2j + 1] = (project(chain(world[j])) - observed[j]) * inv_sigma,
  // with the first N intrinsics from `block` and the others `fixed`.
  template <int N, typename T, typename Chain>
  void Project(const T* block, const Chain& chain, T* residual) const {
    static_assert(N > kV0 && N <= kIntrinsicsBlock);
    T intrinsics[kIntrinsicsBlock];
    for (int i = 0; i < N; ++i) intrinsics[i] = block[i];
    for (int i = N; i < kIntrinsicsBlock; ++i) intrinsics[i] = T(fixed[static_cast<size_t>(i)]);
    const T zero[3] = {T(0), T(0), T(0)};
    T o[3], e[3][3];
    chain(zero, o);
    for (int i = 0; i < 3; ++i) {
      T unit[3] = {T(0), T(0), T(0)};
      unit[i] = T(1);
      chain(unit, e[i]);
      for (int r = 0; r < 3; ++r) e[i][r] -= o[r];
    }
    for (size_t j = 0; j < world.size(); ++j) {
      const Eigen::Vector3d& w = world[j];
      T pc[3], uv[2];
      for (int r = 0; r < 3; ++r)
        pc[r] = o[r] + e[0][r] * w.x() + e[1][r] * w.y() + e[2][r] * w.z();
      ProjectPoint(intrinsics, pc, uv);
      residual[2 * j] = (uv[0] - observed[j].x()) * inv_sigma;
      residual[2 * j + 1] = (uv[1] - observed[j].y()) * inv_sigma;
    }
  }
};

// View 0 (equation 5): the points through camera_0_from_world. N: the
// intrinsics block's size (kIntrinsicsBlock, or kPinholeBlock).
template <int N = kIntrinsicsBlock>
struct View0Residual {
  ViewPoints points;

  template <typename T>
  bool operator()(const T* intrinsics, const T* camera0_from_world, T* residual) const {
    points.Project<N>(
        intrinsics, [&](const T* pw, T* pc) { Apply(camera0_from_world, pw, pc); }, residual);
    return true;
  }
};

// View k > 0 (equations 6, 7): camera_k_from_world = X * D_k^-1 * M_k * D_0
// * X^-1 * camera_0_from_world, where M_k = robot_k_from_base * base_from_robot_0
// as measured and D are the pose corrections (zero for exact poses).
template <int N = kIntrinsicsBlock>
struct ViewKResidual {
  ViewPoints points;
  Rigid robot_k_from_robot_0;

  // General poses: with the corrections D_0 and D_k.
  template <typename T>
  bool operator()(const T* intrinsics, const T* camera_from_robot, const T* camera0_from_world,
                  const T* correction0, const T* correctionk, T* residual) const {
    points.Project<N>(
        intrinsics,
        [&](const T* pw, T* pc) {
          Chain(camera_from_robot, camera0_from_world, correction0, correctionk, pw, pc);
        },
        residual);
    return true;
  }
  // Exact poses (both views' from pan/tilt steps): no corrections, fewer
  // derivatives to carry.
  template <typename T>
  bool operator()(const T* intrinsics, const T* camera_from_robot, const T* camera0_from_world,
                  T* residual) const {
    points.Project<N>(
        intrinsics,
        [&](const T* pw, T* pc) {
          Chain<T>(camera_from_robot, camera0_from_world, nullptr, nullptr, pw, pc);
        },
        residual);
    return true;
  }

  // A world point pw in camera k's frame.
  template <typename T>
  void Chain(const T* camera_from_robot, const T* camera0_from_world, const T* correction0,
             const T* correctionk, const T* pw, T* out) const {
    T p1[3], p2[3], p3[3], p4[3], p5[3];
    Apply(camera0_from_world, pw, p1);
    ApplyInverse(camera_from_robot, p1, p2);
    if (correction0 != nullptr) {
      Apply(correction0, p2, p3);
    } else {
      std::copy(p2, p2 + 3, p3);
    }
    ApplyConstant(robot_k_from_robot_0, p3, p4);
    if (correctionk != nullptr) {
      ApplyInverse(correctionk, p4, p5);
    } else {
      std::copy(p4, p4 + 3, p5);
    }
    Apply(camera_from_robot, p5, out);
  }
};

// The `axes` kinematics (conventions.md) on a point: out = R(a, angle) p
// about the unit axis a = [cos skew, sin skew, 0] through d = [0, 0, offset]
// (Rodrigues' formula on p - d).
template <typename T>
void RotateAboutTiltAxis(const T* kinematics, double angle, const T* p, T* out) {
  using std::cos, std::sin;
  const T a[3] = {cos(kinematics[0]), sin(kinematics[0]), T(0)};
  const T q[3] = {p[0], p[1], p[2] - kinematics[1]};
  const T dot = a[0] * q[0] + a[1] * q[1];
  const T cross[3] = {a[1] * q[2], -a[0] * q[2], a[0] * q[1] - a[1] * q[0]};
  const double c = std::cos(angle), s = std::sin(angle);
  for (int i = 0; i < 3; ++i) out[i] = q[i] * c + cross[i] * s + a[i] * dot * (1 - c);
  out[2] += kinematics[1];
}

// out = Ry(angle) p
template <typename T>
void RotateAboutPanAxis(double angle, const T* p, T* out) {
  const double c = std::cos(angle), s = std::sin(angle);
  out[0] = c * p[0] + s * p[2];
  out[1] = p[1];
  out[2] = -s * p[0] + c * p[2];
}

// out = robot_k_from_base(k) * base_from_robot(0) * p under the `axes`
// kinematics, parameter block {axis_skew_rad, axis_offset_m}.
template <typename T>
void RobotKFromRobot0(const T* kinematics, const PanTilt& view0, const PanTilt& viewk, const T* p,
                      T* out) {
  T a[3], b[3], c[3];
  RotateAboutTiltAxis(kinematics, view0.tilt_rad, p, a);
  RotateAboutPanAxis(view0.pan_rad, a, b);  // base frame
  RotateAboutPanAxis(-viewk.pan_rad, b, c);
  RotateAboutTiltAxis(kinematics, -viewk.tilt_rad, c, out);
}

// View k > 0 under the `axes` kinematics (equations 6, 7 with robot_k_from
// robot_0 a function of the skew and offset): exact poses only.
template <int N = kIntrinsicsBlock>
struct ViewKAxesResidual {
  ViewPoints points;
  PanTilt view0, viewk;

  template <typename T>
  bool operator()(const T* intrinsics, const T* camera_from_robot, const T* camera0_from_world,
                  const T* kinematics, T* residual) const {
    points.Project<N>(
        intrinsics,
        [&](const T* pw, T* pc) {
          T p1[3], p2[3], p3[3];
          Apply(camera0_from_world, pw, p1);
          ApplyInverse(camera_from_robot, p1, p2);
          RobotKFromRobot0(kinematics, view0, viewk, p2, p3);
          Apply(camera_from_robot, p3, pc);
        },
        residual);
    return true;
  }
};

struct PosePriorResidual {
  double inv_rotation_rad;
  double inv_translation_m;

  template <typename T>
  bool operator()(const T* correction, T* residual) const {
    for (int i = 0; i < 3; ++i) residual[i] = correction[i] * inv_rotation_rad;
    for (int i = 3; i < kRigidBlock; ++i) residual[i] = correction[i] * inv_translation_m;
    return true;
  }
};

}  // namespace pthead::calib::internal
