// JSON readers and writers for the conventions' building blocks (rigid
// transforms, intrinsics, charts), shared by the file formats and by the
// daemon's config. Readers name the bad member by its JSON path.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/kinematics.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/rigid.h"
#include "pthead/result.h"

namespace pthead::calib::json_io {

// Each reader takes `where`, the file and JSON path of `j` ("cfg.json: $.sim"),
// and fails with kParse: "<where>.<member>: expected ..., got ...".
Error Invalid(std::string_view where, std::string_view expected, const nlohmann::json& got);
// The first member of object `j` not in `known`, and the known name nearest
// to it (empty when none is near); nothing when all are known.
struct UnknownMember {
  std::string name, nearest;
};
std::optional<UnknownMember> FirstUnknownMember(const nlohmann::json& j,
                                                std::initializer_list<std::string_view> known);
// `names` joined by ", ".
std::string NameList(std::initializer_list<std::string_view> names);
// kParse for the first member of object `j` not in `known`, naming it, its
// path and the nearest known name: "<where>.tlt_deg: unknown member; did
// you mean tilt_deg?".
Status OnlyKnownMembers(const nlohmann::json& j, std::string_view where,
                        std::initializer_list<std::string_view> known);
// For the public file formats, whose readers take members they do not know
// (docs/files.md): kParse only for a member within two edits of a known
// one, which is a misspelling rather than a newer writer's addition:
// "<where>.til_steps: unknown member; did you mean tilt_steps?".
Status NoMisspeltMembers(const nlohmann::json& j, std::string_view where,
                         std::initializer_list<std::string_view> known);
// The name in `known` nearest to `name` (edit distance), or empty if none is near.
std::string Nearest(std::string_view name, std::initializer_list<std::string_view> known);

// A number as a person writes it: 1, 0.25, 1e+308 (not 1.0 or 1000000.0).
std::string NumberText(double v);
// A finite number within [lo, hi] at j, or kParse naming `where` and the range.
Result<double> NumberIn(const nlohmann::json& j, std::string_view where, double lo, double hi);

Result<double> Number(const nlohmann::json& j, std::string_view where);
Result<long> Integer(const nlohmann::json& j, std::string_view where);
Result<std::string> String(const nlohmann::json& j, std::string_view where);
// Optional member `key` of object `j`, range-checked, into *out when present
// (left as it is when absent): "<where>.<key>: expected a number from lo to hi".
Status OptionalNumber(const nlohmann::json& j, std::string_view key, std::string_view where,
                      double lo, double hi, double* out);
Status OptionalInteger(const nlohmann::json& j, std::string_view key, std::string_view where,
                       long lo, long hi, int* out);
// The member `key` of object `j`; kParse naming it when absent.
Result<const nlohmann::json*> Member(const nlohmann::json& j, std::string_view key,
                                     std::string_view where);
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

// Parses text as one JSON value, failing with kParse naming `file` and the
// position; a NUL byte or a member named twice in one object fails too.
Result<nlohmann::json> ParseText(const std::string& text, std::string_view file);

// The largest JSON file read: a config, a session of hundreds of views.
inline constexpr std::uint64_t kMaxJsonFileBytes = 64ull << 20;

// Reads and parses a regular file of at most `max_bytes` (kNotFound, kIo,
// kInvalidArgument or kParse, each naming it).
Result<nlohmann::json> ReadFile(const std::string& file,
                                std::uint64_t max_bytes = kMaxJsonFileBytes);

}  // namespace pthead::calib::json_io
