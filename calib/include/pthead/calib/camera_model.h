// The camera model of conventions.md: pinhole (paper equation 1) with
// optional skew and OpenCV's Brown-Conrady distortion on the normalised
// coordinates (x/z, y/z), applied before ku, kv, u0, v0.
//
//   u = ku * x'' + skew * y'' + u0,   v = kv * y'' + v0
#pragma once

#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace pthead::calib {

// Which intrinsic parameters a calibration estimates. The rest stay zero.
enum class CameraModel {
  kPinhole,  // ku, kv, u0, v0: the paper's four (the default)
  kSkew,     // + skew
  kRadial2,  // + k1, k2
  kOpenCV5,  // + k1, k2, p1, p2, k3
};

std::string_view ToString(CameraModel model);
std::optional<CameraModel> ParseCameraModel(std::string_view name);
// All model names, for help texts: "pinhole, skew, radial2, opencv5".
std::string CameraModelNames();

// Intrinsics as a flat block, the layout the solver optimises.
enum IntrinsicIndex : int { kKu, kKv, kU0, kV0, kSkewIdx, kK1, kK2, kP1, kP2, kK3, kNumIntrinsics };

// Indices of kIntrinsic* that a model leaves free.
std::vector<int> FreeIntrinsics(CameraModel model);

struct Intrinsics {
  double ku = 0, kv = 0, u0 = 0, v0 = 0, skew = 0;
  std::array<double, 5> distortion{};  // k1, k2, p1, p2, k3

  [[nodiscard]] std::array<double, kNumIntrinsics> ToArray() const;
  static Intrinsics FromArray(const double* p);
};

// Projects a point in the camera frame with a flat intrinsics block. Templated
// so that Ceres can differentiate it; `p` is laid out as IntrinsicIndex.
template <typename T>
void ProjectPoint(const T* p, const T* x_camera, T* uv) {
  const T xn = x_camera[0] / x_camera[2];
  const T yn = x_camera[1] / x_camera[2];
  const T r2 = xn * xn + yn * yn;
  const T radial = T(1) + r2 * (p[kK1] + r2 * (p[kK2] + r2 * p[kK3]));
  const T xd = xn * radial + T(2) * p[kP1] * xn * yn + p[kP2] * (r2 + T(2) * xn * xn);
  const T yd = yn * radial + p[kP1] * (r2 + T(2) * yn * yn) + T(2) * p[kP2] * xn * yn;
  uv[0] = p[kKu] * xd + p[kSkewIdx] * yd + p[kU0];
  uv[1] = p[kKv] * yd + p[kV0];
}

// Pixel coordinates of a point given in the camera frame (z > 0).
Eigen::Vector2d Project(const Intrinsics& intrinsics, const Eigen::Vector3d& x_camera);

// Undistorted normalised coordinates (x/z, y/z) of a pixel: the inverse of
// Project up to depth. Iterative for distortion; exact without it.
Eigen::Vector2d Unproject(const Intrinsics& intrinsics, const Eigen::Vector2d& uv);

}  // namespace pthead::calib
