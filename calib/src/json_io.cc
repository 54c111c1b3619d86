#include "pthead/calib/json_io.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <tuple>
#include <vector>

#include "pthead/files.h"
#include "pthead/json_text.h"

namespace pthead::calib::json_io {
namespace {

std::string Join(std::string_view where, std::string_view key) {
  return std::string(where) + "." + std::string(key);
}

std::string Index(std::string_view where, size_t i) {
  return std::string(where) + "[" + std::to_string(i) + "]";
}

std::string Describe(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null:
      return "null";
    case nlohmann::json::value_t::boolean:
      return "a boolean";
    case nlohmann::json::value_t::string:
      return "a string";
    case nlohmann::json::value_t::array:
      return "an array of " + std::to_string(j.size());
    case nlohmann::json::value_t::object:
      return "an object";
    case nlohmann::json::value_t::discarded:
      return "nothing";
    default: {
      std::string s = j.dump();
      return s.size() > 24 ? s.substr(0, 24) + "..." : s;
    }
  }
}

}  // namespace

Error Invalid(std::string_view where, std::string_view expected, const nlohmann::json& got) {
  return MakeError(ErrorCode::kParse, std::string(where) + ": expected " + std::string(expected) +
                                          ", got " + Describe(got));
}

namespace {

// Levenshtein distance, one row at a time.
size_t EditDistance(std::string_view a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

}  // namespace

std::string Nearest(std::string_view name, std::initializer_list<std::string_view> known) {
  std::string best;
  size_t best_distance = std::max<size_t>(2, name.size() / 3) + 1;  // near: a third of it, or 2
  for (std::string_view k : known) {
    const size_t d = EditDistance(name, k);
    const bool prefix =
        k.size() > name.size() ? k.substr(0, name.size()) == name : name.substr(0, k.size()) == k;
    if (d < best_distance || (prefix && best.empty())) {
      best = std::string(k);
      best_distance = d;
    }
  }
  return best;
}

std::optional<UnknownMember> FirstUnknownMember(const nlohmann::json& j,
                                                std::initializer_list<std::string_view> known) {
  if (!j.is_object()) return std::nullopt;
  for (const auto& [key, value] : j.items()) {
    if (std::find(known.begin(), known.end(), key) == known.end()) {
      return UnknownMember{key, Nearest(key, known)};
    }
  }
  return std::nullopt;
}

std::string NameList(std::initializer_list<std::string_view> names) {
  std::string list;
  for (std::string_view k : names) list += (list.empty() ? "" : ", ") + std::string(k);
  return list;
}

Status OnlyKnownMembers(const nlohmann::json& j, std::string_view where,
                        std::initializer_list<std::string_view> known) {
  const std::optional<UnknownMember> unknown = FirstUnknownMember(j, known);
  if (!unknown) return {};
  return MakeError(
      ErrorCode::kParse,
      std::string(where) + "." + unknown->name + ": unknown member" +
          (unknown->nearest.empty() ? "" : "; did you mean " + unknown->nearest + "?") +
          " (known: " + NameList(known) + ")");
}

Status NoMisspeltMembers(const nlohmann::json& j, std::string_view where,
                         std::initializer_list<std::string_view> known) {
  if (!j.is_object()) return {};
  for (const auto& [key, value] : j.items()) {
    if (std::find(known.begin(), known.end(), key) != known.end()) continue;
    for (std::string_view k : known) {
      if (key.size() > 3 && EditDistance(key, k) <= 2) {
        return MakeError(ErrorCode::kParse, std::string(where) + "." + key +
                                                ": unknown member; did you mean " + std::string(k) +
                                                "?");
      }
    }
  }
  return {};
}

Result<double> Number(const nlohmann::json& j, std::string_view where) {
  if (!j.is_number()) return Invalid(where, "a number", j);
  const double v = j.get<double>();
  if (!std::isfinite(v)) return Invalid(where, "a finite number", j);
  return v;
}

Result<long> Integer(const nlohmann::json& j, std::string_view where) {
  if (j.is_number_integer()) {
    if (j.is_number_unsigned() && j.get<unsigned long>() > static_cast<unsigned long>(LONG_MAX)) {
      return Invalid(where, "an integer in range", j);
    }
    return j.get<long>();
  }
  return Invalid(where, "an integer", j);
}

Result<std::string> String(const nlohmann::json& j, std::string_view where) {
  if (!j.is_string()) return Invalid(where, "a string", j);
  return j.get<std::string>();
}

std::string NumberText(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.15g", v);
  return text;
}

Result<double> NumberIn(const nlohmann::json& j, std::string_view where, double lo, double hi) {
  auto v = Number(j, where);
  if (!v) return v.error();
  if (*v < lo || *v > hi) {
    return Invalid(where, "a number from " + NumberText(lo) + " to " + NumberText(hi), j);
  }
  return v;
}

Status OptionalNumber(const nlohmann::json& j, std::string_view key, std::string_view where,
                      double lo, double hi, double* out) {
  if (!j.is_object() || !j.contains(std::string(key))) return {};
  auto v = NumberIn(j[std::string(key)], Join(where, key), lo, hi);
  if (!v) return v.error();
  *out = *v;
  return {};
}

Status OptionalInteger(const nlohmann::json& j, std::string_view key, std::string_view where,
                       long lo, long hi, int* out) {
  if (!j.is_object() || !j.contains(std::string(key))) return {};
  const nlohmann::json& m = j[std::string(key)];
  auto v = Integer(m, Join(where, key));
  if (!v) return v.error();
  if (*v < lo || *v > hi) {
    return Invalid(Join(where, key),
                   "an integer from " + std::to_string(lo) + " to " + std::to_string(hi), m);
  }
  *out = static_cast<int>(*v);
  return {};
}

Result<const nlohmann::json*> Member(const nlohmann::json& j, std::string_view key,
                                     std::string_view where) {
  if (!j.is_object()) return Invalid(where, "an object", j);
  auto it = j.find(std::string(key));
  if (it == j.end()) {
    return MakeError(ErrorCode::kParse, Join(where, key) + ": missing (required)");
  }
  return &*it;
}

namespace {
template <int N>
Result<Eigen::Matrix<double, N, 1>> Vec(const nlohmann::json& j, std::string_view where) {
  if (!j.is_array() || j.size() != N) {
    return Invalid(where, "an array of " + std::to_string(N) + " numbers", j);
  }
  Eigen::Matrix<double, N, 1> v;
  for (size_t i = 0; i < static_cast<size_t>(N); ++i) {
    auto x = Number(j[i], Index(where, i));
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
  const std::string rwhere = Join(where, "R");
  if (!(*R)->is_array() || (*R)->size() != 3) return Invalid(rwhere, "3 rows of 3 numbers", **R);
  Rigid T;
  for (size_t r = 0; r < 3; ++r) {
    auto row = Vector3((**R)[r], Index(rwhere, r));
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
  auto tv = Vector3(**t, Join(where, "t"));
  if (!tv) return tv.error();
  T.t = *tv;
  return T;
}

Result<Kinematics> KinematicsFromJson(const nlohmann::json& j, std::string_view where) {
  if (!j.is_object()) return Invalid(where, "an object", j);
  auto m = Member(j, "model", where);
  if (!m) return m.error();
  auto name = String(**m, Join(where, "model"));
  if (!name) return name.error();
  auto model = ParseKinematicsModel(*name);
  if (!model) return Invalid(Join(where, "model"), KinematicsModelNames(), **m);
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
    auto v = NumberIn(**m, Join(where, key), lo, hi);
    if (!v) return v.error();
    *out = *v;
  }
  if (auto st = OptionalNumber(j, "skew", where, -kMaxFocalPx, kMaxFocalPx, &k.skew); !st) {
    return st.error();
  }
  if (j.contains("distortion")) {
    const auto& d = j["distortion"];
    const std::string dwhere = Join(where, "distortion");
    if (!d.is_array() || d.size() != 5) return Invalid(dwhere, "[k1, k2, p1, p2, k3]", d);
    for (size_t i = 0; i < 5; ++i) {
      auto v = NumberIn(d[i], Index(dwhere, i), -kMaxDistortion, kMaxDistortion);
      if (!v) return v.error();
      k.distortion[i] = *v;
    }
  }
  return k;
}

Result<Chart> ChartFromJson(const nlohmann::json& j, std::string_view where) {
  auto type = Member(j, "type", where);
  if (!type) return type.error();
  auto name = String(**type, Join(where, "type"));
  if (!name) return name.error();
  Chart chart;
  if (*name == "chessboard") {
    chart.type = Chart::Type::kChessboard;
    auto ic = Member(j, "inner_corners", where);
    if (!ic) return ic.error();
    const std::string iwhere = Join(where, "inner_corners");
    if (!(*ic)->is_array() || (*ic)->size() != 2) return Invalid(iwhere, "[cols, rows]", **ic);
    auto cols = Integer((**ic)[0], Index(iwhere, 0));
    if (!cols) return cols.error();
    auto rows = Integer((**ic)[1], Index(iwhere, 1));
    if (!rows) return rows.error();
    if (*cols < 3 || *rows < 3 || *cols > 1000 || *rows > 1000) {
      return MakeError(ErrorCode::kParse, iwhere + ": expected 3 to 1000 inner corners each way");
    }
    chart.cols = static_cast<int>(*cols);
    chart.rows = static_cast<int>(*rows);
    auto s = Member(j, "square_size_m", where);
    if (!s) return s.error();
    auto size = Number(**s, Join(where, "square_size_m"));
    if (!size) return size.error();
    if (!(*size > 0)) {
      return MakeError(ErrorCode::kParse,
                       Join(where, "square_size_m") + ": expected a positive size in metres");
    }
    chart.square_size_m = *size;
    return chart;
  }
  if (*name == "points") {
    chart.type = Chart::Type::kPoints;
    auto pts = Member(j, "points", where);
    if (!pts) return pts.error();
    const std::string pwhere = Join(where, "points");
    if (!(*pts)->is_array() || (*pts)->size() < 7) {
      return Invalid(pwhere, "an array of at least 7 [x, y, z] points", **pts);
    }
    for (size_t i = 0; i < (*pts)->size(); ++i) {
      auto p = Vector3((**pts)[i], Index(pwhere, i));
      if (!p) return p.error();
      chart.points.push_back(*p);
    }
    return chart;
  }
  return Invalid(Join(where, "type"), "\"chessboard\" or \"points\"", **type);
}

Result<ImageSize> ImageSizeFromJson(const nlohmann::json& j, std::string_view where) {
  if (!j.is_array() || j.size() != 2) return Invalid(where, "[width, height]", j);
  auto w = Integer(j[0], Index(where, 0));
  if (!w) return w.error();
  auto h = Integer(j[1], Index(where, 1));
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

Result<nlohmann::json> ParseText(const std::string& text, std::string_view file) {
  if (auto at = NulByte(text)) {
    return MakeError(ErrorCode::kParse, std::string(file) +
                                            ": not valid JSON (a NUL byte at byte " +
                                            std::to_string(*at + 1) + ")");
  }
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for 1e400
    return MakeError(ErrorCode::kParse,
                     std::string(file) + ": not valid JSON (" +
                         std::string(e.what()).substr(std::string(e.what()).find(' ') + 1) + ")");
  }
  // Which of two values was meant cannot be told: neither is taken.
  if (auto twice = DuplicateMember(text)) {
    return MakeError(ErrorCode::kParse,
                     std::string(file) + ": " + *twice + " appears twice; keep one of them");
  }
  return doc;
}

Result<nlohmann::json> ReadFile(const std::string& file, std::uint64_t max_bytes) {
  auto text = ReadRegularFile(file, max_bytes);
  if (!text) return text.error();
  return ParseText(*text, file);
}

}  // namespace pthead::calib::json_io
