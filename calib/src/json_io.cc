#include "pthead/calib/json_io.h"

#include <cmath>
#include <vector>

namespace pthead::calib::json_io {

namespace {
template <int N>
Result<Eigen::Matrix<double, N, 1>> Vec(const nlohmann::json& j, std::string_view where) {
  if (!j.is_array() || j.size() != N) {
    return Invalid(where, "an array of " + std::to_string(N) + " numbers", j);
  }
  Eigen::Matrix<double, N, 1> v;
  for (size_t i = 0; i < static_cast<size_t>(N); ++i) {
    auto x = Number(j[i], ElementPath(where, i));
    if (!x) return x.error();
    v(static_cast<Eigen::Index>(i)) = *x;
  }
  return v;
}
}  // namespace

Result<Eigen::Vector3d> Vector3(const nlohmann::json& j, std::string_view where) {
  return Vec<3>(j, where);
}

Result<Eigen::Vector2d> Vector2(const nlohmann::json& j, std::string_view where) {
  return Vec<2>(j, where);
}

Result<Rigid> RigidFromJson(const nlohmann::json& j, std::string_view where) {
  auto R = Member(j, "R", where);
  if (!R) return R.error();
  const std::string rwhere = MemberPath(where, "R");
  if (!(*R)->is_array() || (*R)->size() != 3) return Invalid(rwhere, "3 rows of 3 numbers", **R);
  Rigid T;
  for (size_t r = 0; r < 3; ++r) {
    auto row = Vector3((**R)[r], ElementPath(rwhere, r));
    if (!row) return row.error();
    T.R.row(static_cast<Eigen::Index>(r)) = row->transpose();
  }
  if ((T.R * T.R.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 ||
      T.R.determinant() < 0) {
    return MakeError(ErrorCode::kParse,
                     rwhere + ": expected a rotation matrix (orthonormal, determinant +1)");
  }
  auto t = Member(j, "t", where);
  if (!t) return t.error();
  auto tv = Vector3(**t, MemberPath(where, "t"));
  if (!tv) return tv.error();
  T.t = *tv;
  return T;
}

Result<Kinematics> KinematicsFromJson(const nlohmann::json& j, std::string_view where) {
  if (!j.is_object()) return Invalid(where, "an object", j);
  auto m = Member(j, "model", where);
  if (!m) return m.error();
  auto name = String(**m, MemberPath(where, "model"));
  if (!name) return name.error();
  auto model = ParseKinematicsModel(*name);
  if (!model) return Invalid(MemberPath(where, "model"), KinematicsModelNames(), **m);
  Kinematics k{*model, 0, 0};
  if (k.model == KinematicsModel::kIdeal) return k;
  double skew_deg = 0;
  for (auto [key, lo, hi, out] : {std::tuple{"axis_skew_deg", -45.0, 45.0, &skew_deg},
                                  std::tuple{"axis_offset_m", -10.0, 10.0, &k.axis_offset_m}}) {
    if (auto present = Member(j, key, where); !present) return present.error();
    if (auto st = OptionalNumber(j, key, where, lo, hi, out); !st) return st.error();
  }
  k.axis_skew_rad = DegToRad(skew_deg);
  return k;
}

Result<Intrinsics> IntrinsicsFromJson(const nlohmann::json& j, std::string_view where) {
  Intrinsics k;
  // Wide enough for any lens on any sensor, narrow enough that a hand-edited
  // 1e308 never reaches the projection (where it overflows to inf).
  const std::tuple<const char*, double*, double, double> required[] = {
      {"ku", &k.ku, kMinFocalPx, kMaxFocalPx},
      {"kv", &k.kv, kMinFocalPx, kMaxFocalPx},
      {"u0", &k.u0, -kMaxPrincipalPointPx, kMaxPrincipalPointPx},
      {"v0", &k.v0, -kMaxPrincipalPointPx, kMaxPrincipalPointPx}};
  for (const auto& [key, out, lo, hi] : required) {
    auto m = Member(j, key, where);
    if (!m) return m.error();
    auto v = NumberIn(**m, MemberPath(where, key), lo, hi);
    if (!v) return v.error();
    *out = *v;
  }
  if (auto st = OptionalNumber(j, "skew", where, -kMaxFocalPx, kMaxFocalPx, &k.skew); !st) {
    return st.error();
  }
  if (j.contains("distortion")) {
    const auto& d = j["distortion"];
    const std::string dwhere = MemberPath(where, "distortion");
    if (!d.is_array() || d.size() != 5) return Invalid(dwhere, "[k1, k2, p1, p2, k3]", d);
    for (size_t i = 0; i < 5; ++i) {
      auto v = NumberIn(d[i], ElementPath(dwhere, i), -kMaxDistortion, kMaxDistortion);
      if (!v) return v.error();
      k.distortion[i] = *v;
    }
  }
  return k;
}

Result<Chart> ChartFromJson(const nlohmann::json& j, std::string_view where) {
  auto type = Member(j, "type", where);
  if (!type) return type.error();
  auto name = String(**type, MemberPath(where, "type"));
  if (!name) return name.error();
  Chart chart;
  if (*name == "chessboard") {
    chart.type = Chart::Type::kChessboard;
    auto ic = Member(j, "inner_corners", where);
    if (!ic) return ic.error();
    const std::string iwhere = MemberPath(where, "inner_corners");
    if (!(*ic)->is_array() || (*ic)->size() != 2) return Invalid(iwhere, "[cols, rows]", **ic);
    auto cols = Integer((**ic)[0], ElementPath(iwhere, 0));
    if (!cols) return cols.error();
    auto rows = Integer((**ic)[1], ElementPath(iwhere, 1));
    if (!rows) return rows.error();
    if (*cols < 3 || *rows < 3 || *cols > 1000 || *rows > 1000) {
      return MakeError(ErrorCode::kParse, iwhere + ": expected 3 to 1000 inner corners each way");
    }
    chart.cols = static_cast<int>(*cols);
    chart.rows = static_cast<int>(*rows);
    auto s = Member(j, "square_size_m", where);
    if (!s) return s.error();
    auto size = Number(**s, MemberPath(where, "square_size_m"));
    if (!size) return size.error();
    if (!(*size > 0)) {
      return MakeError(ErrorCode::kParse,
                       MemberPath(where, "square_size_m") + ": expected a positive size in metres");
    }
    chart.square_size_m = *size;
    return chart;
  }
  if (*name == "points") {
    chart.type = Chart::Type::kPoints;
    auto pts = Member(j, "points", where);
    if (!pts) return pts.error();
    const std::string pwhere = MemberPath(where, "points");
    if (!(*pts)->is_array() || (*pts)->size() < 7) {
      return Invalid(pwhere, "an array of at least 7 [x, y, z] points", **pts);
    }
    for (size_t i = 0; i < (*pts)->size(); ++i) {
      auto p = Vector3((**pts)[i], ElementPath(pwhere, i));
      if (!p) return p.error();
      chart.points.push_back(*p);
    }
    return chart;
  }
  return Invalid(MemberPath(where, "type"), "\"chessboard\" or \"points\"", **type);
}

Result<ImageSize> ImageSizeFromJson(const nlohmann::json& j, std::string_view where) {
  if (!j.is_array() || j.size() != 2) return Invalid(where, "[width, height]", j);
  auto w = Integer(j[0], ElementPath(where, 0));
  if (!w) return w.error();
  auto h = Integer(j[1], ElementPath(where, 1));
  if (!h) return h.error();
  if (*w < 16 || *h < 16 || *w > 65536 || *h > 65536) {
    return MakeError(ErrorCode::kParse,
                     std::string(where) + ": expected a width and height of 16 to 65536 pixels");
  }
  return ImageSize{static_cast<int>(*w), static_cast<int>(*h)};
}

nlohmann::json ToJson(const Rigid& T) {
  nlohmann::json R = nlohmann::json::array();
  for (int r = 0; r < 3; ++r) R.push_back({T.R(r, 0), T.R(r, 1), T.R(r, 2)});
  return {{"R", R}, {"t", {T.t.x(), T.t.y(), T.t.z()}}};
}

nlohmann::json ToJson(const Intrinsics& k) {
  return {{"ku", k.ku},
          {"kv", k.kv},
          {"u0", k.u0},
          {"v0", k.v0},
          {"skew", k.skew},
          {"distortion", std::vector<double>(k.distortion.begin(), k.distortion.end())}};
}

nlohmann::json ToJson(const Kinematics& k) {
  if (k.model == KinematicsModel::kIdeal) return {{"model", "ideal"}};
  return {{"model", "axes"},
          {"axis_skew_deg", RadToDeg(k.axis_skew_rad)},
          {"axis_offset_m", k.axis_offset_m}};
}

nlohmann::json ToJson(const Chart& chart) {
  if (chart.type == Chart::Type::kChessboard) {
    return {{"type", "chessboard"},
            {"inner_corners", {chart.cols, chart.rows}},
            {"square_size_m", chart.square_size_m}};
  }
  nlohmann::json pts = nlohmann::json::array();
  for (const auto& p : chart.points) pts.push_back({p.x(), p.y(), p.z()});
  return {{"type", "points"}, {"points", pts}};
}

}  // namespace pthead::calib::json_io
