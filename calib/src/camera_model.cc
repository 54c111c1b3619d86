#include "pthead/calib/camera_model.h"

#include <cmath>

#include "pthead/names.h"

namespace pthead::calib {

namespace {
constexpr Named<CameraModel> kCameraModels[] = {{CameraModel::kPinhole, "pinhole"},
                                                {CameraModel::kSkew, "skew"},
                                                {CameraModel::kRadial2, "radial2"},
                                                {CameraModel::kOpenCV5, "opencv5"}};
}  // namespace

std::string_view ToString(CameraModel model) { return NameOf(kCameraModels, model); }

std::optional<CameraModel> ParseCameraModel(std::string_view name) {
  return ValueNamed(kCameraModels, name);
}

std::string CameraModelNames() { return NamesOf(kCameraModels); }

std::vector<int> FreeIntrinsics(CameraModel model) {
  std::vector<int> free = {kKu, kKv, kU0, kV0};
  switch (model) {
    case CameraModel::kPinhole:
      break;
    case CameraModel::kSkew:
      free.push_back(kSkewIdx);
      break;
    case CameraModel::kRadial2:
      free.insert(free.end(), {kK1, kK2});
      break;
    case CameraModel::kOpenCV5:
      free.insert(free.end(), {kK1, kK2, kP1, kP2, kK3});
      break;
  }
  return free;
}

std::array<double, kNumIntrinsics> Intrinsics::ToArray() const {
  return {
      ku,           kv, u0, v0, skew, distortion[0], distortion[1], distortion[2], distortion[3],
      distortion[4]};
}

Intrinsics Intrinsics::FromArray(const double* p) {
  Intrinsics k;
  k.ku = p[kKu];
  k.kv = p[kKv];
  k.u0 = p[kU0];
  k.v0 = p[kV0];
  k.skew = p[kSkewIdx];
  k.distortion = {p[kK1], p[kK2], p[kP1], p[kP2], p[kK3]};
  return k;
}

Eigen::Vector2d Project(const Intrinsics& intrinsics, const Eigen::Vector3d& x_camera) {
  const auto p = intrinsics.ToArray();
  Eigen::Vector2d uv;
  ProjectPoint(p.data(), x_camera.data(), uv.data());
  return uv;
}

Eigen::Vector2d Unproject(const Intrinsics& k, const Eigen::Vector2d& uv) {
  // Invert the affine part exactly, then the distortion by fixed-point
  // iteration (as cv::undistortPoints does), which converges for the mild
  // distortion of real lenses.
  const double yd = (uv.y() - k.v0) / k.kv;
  const double xd = (uv.x() - k.u0 - k.skew * yd) / k.ku;
  const auto& d = k.distortion;
  if (d == std::array<double, 5>{}) return {xd, yd};
  double x = xd, y = yd;
  for (int i = 0; i < 50; ++i) {
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]));
    const double dx = 2 * d[2] * x * y + d[3] * (r2 + 2 * x * x);
    const double dy = d[2] * (r2 + 2 * y * y) + 2 * d[3] * x * y;
    const double nx = (xd - dx) / radial, ny = (yd - dy) / radial;
    const bool done = std::abs(nx - x) < 1e-15 && std::abs(ny - y) < 1e-15;
    x = nx;
    y = ny;
    if (done) break;
  }
  return {x, y};
}

}  // namespace pthead::calib
