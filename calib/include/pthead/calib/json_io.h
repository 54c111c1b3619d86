// JSON readers and writers for the conventions' building blocks (rigid
// transforms, intrinsics, charts), shared by the file formats and by the
// daemon's config. Readers name the bad member by its JSON path. The
// generic readers (members, numbers, whole files) are base's
// pthead/json_io.h, which this namespace takes in, so that one
// `json_io::` reaches both.
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string_view>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/kinematics.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/rigid.h"
#include "pthead/json_io.h"
#include "pthead/result.h"

namespace pthead::calib::json_io {

using namespace ::pthead::json_io;  // NOLINT(google-build-using-namespace)

Result<Eigen::Vector3d> Vector3(const nlohmann::json& j, std::string_view where);
Result<Eigen::Vector2d> Vector2(const nlohmann::json& j, std::string_view where);
// {"R": [[...]x3], "t": [x, y, z]}, R orthonormal with det +1.
Result<Rigid> RigidFromJson(const nlohmann::json& j, std::string_view where);
// The ranges IntrinsicsFromJson takes: focal lengths (and skew) in pixels,
// the principal point in pixels, each distortion coefficient.
inline constexpr double kMinFocalPx = 1, kMaxFocalPx = 1e6;
inline constexpr double kMaxPrincipalPointPx = 1e6;
inline constexpr double kMaxDistortion = 1e6;
// {"ku", "kv", "u0", "v0", optional "skew", optional "distortion": [5]},
// each within the ranges above.
Result<Intrinsics> IntrinsicsFromJson(const nlohmann::json& j, std::string_view where);
// {"type": "chessboard", "inner_corners": [c, r], "square_size_m": s} or
// {"type": "points", "points": [[x, y, z], ...]}.
Result<Chart> ChartFromJson(const nlohmann::json& j, std::string_view where);
// {"model": "ideal"} or {"model": "axes", "axis_skew_deg": s, "axis_offset_m": d}
// (conventions.md).
Result<Kinematics> KinematicsFromJson(const nlohmann::json& j, std::string_view where);
// [width, height], both positive.
Result<ImageSize> ImageSizeFromJson(const nlohmann::json& j, std::string_view where);

nlohmann::json ToJson(const Rigid& T);
nlohmann::json ToJson(const Intrinsics& k);
nlohmann::json ToJson(const Chart& chart);
nlohmann::json ToJson(const Kinematics& kinematics);

}  // namespace pthead::calib::json_io
