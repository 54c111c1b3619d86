#include "pthead/calib/files.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <ctime>
#include <future>
#include <optional>

#include "pthead/calib/json_io.h"

namespace pthead::calib {
namespace fs = std::filesystem;
using nlohmann::json;
namespace {

std::string At(const std::string& where, size_t i) { return where + "[" + std::to_string(i) + "]"; }

// 2026-12-13T03:04:09.456Z, as NowIso8601 writes it (the fraction optional).
bool IsIso8601(const std::string& t) {
  static const std::string shape = "dddd-dd-ddTdd:dd:dd";
  if (t.size() < shape.size() + 1 || t.size() > 40 || t.back() != 'Z') return false;
  for (size_t i = 0; i < shape.size(); ++i) {
    if (shape[i] == 'd' ? !std::isdigit(static_cast<unsigned char>(t[i])) : t[i] != shape[i])
      return false;
  }
  const std::string rest = t.substr(shape.size(), t.size() - shape.size() - 1);
  if (rest.empty()) return true;
  return rest.size() >= 2 && rest[0] == '.' &&
         std::all_of(rest.begin() + 1, rest.end(),
                     [](char c) { return std::isdigit(static_cast<unsigned char>(c)) != 0; });
}

// A view's pose, in exactly one of its three forms (files.md).
Status ReadViewPose(const json& j, const std::string& where, SessionView* v) {
  const bool steps = j.contains("pan_steps") || j.contains("tilt_steps");
  const bool degrees = j.contains("pan_deg") || j.contains("tilt_deg");
  const bool rigid = j.contains("base_from_robot");
  if (int(steps) + int(degrees) + int(rigid) != 1) {
    return MakeError(ErrorCode::kParse,
                     where +
                         ": expected exactly one pose: pan_steps/tilt_steps, pan_deg/tilt_deg "
                         "or base_from_robot");
  }
  if (steps) {
    v->pose_form = SessionView::PoseForm::kSteps;
    for (auto [key, out] :
         {std::pair{"pan_steps", &v->pan_steps}, std::pair{"tilt_steps", &v->tilt_steps}}) {
      auto m = json_io::Member(j, key, where);
      if (!m) return m.error();
      auto n = json_io::Integer(**m, where + "." + key);
      if (!n) return n.error();
      *out = *n;
    }
  } else if (degrees) {
    v->pose_form = SessionView::PoseForm::kDegrees;
    for (auto [key, out] :
         {std::pair{"pan_deg", &v->pan_deg}, std::pair{"tilt_deg", &v->tilt_deg}}) {
      auto m = json_io::Member(j, key, where);
      if (!m) return m.error();
      auto n = json_io::Number(**m, where + "." + key);
      if (!n) return n.error();
      *out = *n;
    }
  } else {
    v->pose_form = SessionView::PoseForm::kRigid;
    auto T = json_io::RigidFromJson(j["base_from_robot"], where + ".base_from_robot");
    if (!T) return T.error();
    v->base_from_robot = *T;
  }
  return {};
}

// A view's measured points: `world` and `image`, pair by pair.
Status ReadViewPoints(const json& p, const std::string& pw, SessionView* v) {
  auto world = json_io::Member(p, "world", pw);
  if (!world) return world.error();
  auto image = json_io::Member(p, "image", pw);
  if (!image) return image.error();
  if (!(*world)->is_array())
    return json_io::Invalid(pw + ".world", "an array of [x, y, z]", **world);
  if (!(*image)->is_array() || (*image)->size() != (*world)->size()) {
    return json_io::Invalid(
        pw + ".image",
        "an array of [u, v] as long as world (" + std::to_string((*world)->size()) + ")", **image);
  }
  for (size_t i = 0; i < (*world)->size(); ++i) {
    auto w = json_io::Vector3((**world)[i], At(pw + ".world", i));
    if (!w) return w.error();
    auto u = json_io::Vector2((**image)[i], At(pw + ".image", i));
    if (!u) return u.error();
    v->world.push_back(*w);
    v->points.push_back(*u);
  }
  return {};
}

Result<SessionView> ReadView(const json& j, const std::string& where) {
  if (!j.is_object()) return json_io::Invalid(where, "an object", j);
  // A misspelt member ("til_steps") would silently leave its axis at 0;
  // members of a newer writer are read without complaint (files.md).
  if (Status st = json_io::NoMisspeltMembers(j, where,
                                             {"pan_steps", "tilt_steps", "pan_deg", "tilt_deg",
                                              "base_from_robot", "image", "points", "settle_ms"});
      !st) {
    return st.error();
  }
  SessionView v;
  if (j.contains("settle_ms")) {
    auto ms = json_io::Number(j["settle_ms"], where + ".settle_ms");
    if (!ms) return ms.error();
    v.settle_ms = *ms;
  }
  if (Status st = ReadViewPose(j, where, &v); !st) return st.error();
  if (j.contains("image")) {
    auto image = json_io::String(j["image"], where + ".image");
    if (!image) return image.error();
    if (image->empty() || fs::path(*image).is_absolute()) {
      return json_io::Invalid(where + ".image", "a path relative to the session folder",
                              j["image"]);
    }
    v.image = *image;
  }
  if (j.contains("points")) {
    if (Status st = ReadViewPoints(j["points"], where + ".points", &v); !st) return st.error();
  }
  if (v.image.empty() && !j.contains("points")) {
    return MakeError(ErrorCode::kParse, where + ": expected an image or points (or both)");
  }
  return v;
}

json CalibrationDocument(const CalibrationFile& r) {
  const Solution& s = r.solution;
  const json stddev =
      s.has_stddev ? StddevToJson(s.stddev, s.calibration.kinematics.model) : json(nullptr);
  json covariance = nullptr;
  if (s.has_stddev && !s.stddev.covariance.empty()) {
    const Covariance& c = s.stddev.covariance;
    json rows = json::array();
    for (Eigen::Index i = 0; i < c.matrix.rows(); ++i) {
      json row = json::array();
      for (Eigen::Index k = 0; k < c.matrix.cols(); ++k) row.push_back(c.matrix(i, k));
      rows.push_back(row);
    }
    covariance = {{"parameters", c.parameters}, {"matrix", rows}};
  }
  json doc = {
      {"format", kCalibrationFormat},
      {"created", r.created},
      {"image_size", {r.image_size.width, r.image_size.height}},
      {"intrinsics", json_io::ToJson(s.calibration.intrinsics)},
      {"camera_from_robot", json_io::ToJson(s.calibration.camera_from_robot)},
      {"camera_from_world", json_io::ToJson(s.calibration.camera_from_world)},
      {"kinematics", json_io::ToJson(s.calibration.kinematics)},
      {"rms_px", s.report.rms_px},
      {"per_view_rms_px", s.report.per_view_rms_px},
      {"stddev", stddev},
      {"method", std::string(ToString(s.method))},
      {"model", std::string(ToString(s.model))},
      {"warnings", s.report.warnings},
      {"initial",
       {{"intrinsics", json_io::ToJson(s.initial.intrinsics)},
        {"camera_from_robot", json_io::ToJson(s.initial.camera_from_robot)},
        {"camera_from_world", json_io::ToJson(s.initial.camera_from_world)},
        {"rms_px", s.report.initial_rms_px}}},
      {"solver",
       {{"termination", s.report.termination},
        {"iterations", s.report.iterations},
        {"cost_evaluations", s.report.cost_evaluations},
        {"solve_time_s", s.report.solve_time_s},
        {"image_sigma_px", s.report.image_sigma_px}}},
  };
  doc["covariance"] = covariance;
  json poses = json::array();
  for (const Rigid& T : s.base_from_robot) poses.push_back(json_io::ToJson(T));
  doc["base_from_robot"] = poses;
  json angles = json::array();
  for (const auto& a : s.pan_tilt) {
    angles.push_back(a ? json{RadToDeg(a->pan_rad), RadToDeg(a->tilt_rad)} : json(nullptr));
  }
  doc["pan_tilt_deg"] = angles;
  if (!r.session.empty()) doc["session"] = r.session;
  doc["frames_per_view"] = r.frames_per_view;
  if (!r.lens.empty()) doc["camera"] = {{"lens", r.lens}};
  if (r.quality.is_object()) doc["quality"] = r.quality;
  if (r.halves.is_object()) doc["halves"] = r.halves;
  if (r.predicted_stddev) {
    doc["predicted_stddev"] = StddevToJson(*r.predicted_stddev, s.calibration.kinematics.model);
  }
  if (r.target == CalibrationFile::Target::kScene) {
    doc["target"] = "scene";
    doc["camera_from_world"] = nullptr;
    doc["initial"]["camera_from_world"] = nullptr;
    doc["stddev"].erase("camera_from_world");
    doc["scene"] = r.scene.is_object() ? r.scene : json::object();
  }
  return doc;
}

}  // namespace

json StddevToJson(const Uncertainty& u, KinematicsModel kinematics) {
  json stddev = {{"ku", u.intrinsics[kKu]},
                 {"kv", u.intrinsics[kKv]},
                 {"u0", u.intrinsics[kU0]},
                 {"v0", u.intrinsics[kV0]},
                 {"skew", u.intrinsics[kSkewIdx]},
                 {"distortion",
                  {u.intrinsics[kK1], u.intrinsics[kK2], u.intrinsics[kP1], u.intrinsics[kP2],
                   u.intrinsics[kK3]}},
                 {"camera_from_robot",
                  {{"rotation_deg",
                    {u.camera_from_robot_rotation_deg.x(), u.camera_from_robot_rotation_deg.y(),
                     u.camera_from_robot_rotation_deg.z()}},
                   {"translation_m",
                    {u.camera_from_robot_translation_m.x(), u.camera_from_robot_translation_m.y(),
                     u.camera_from_robot_translation_m.z()}}}},
                 {"camera_from_world",
                  {{"rotation_deg",
                    {u.camera_from_world_rotation_deg.x(), u.camera_from_world_rotation_deg.y(),
                     u.camera_from_world_rotation_deg.z()}},
                   {"translation_m",
                    {u.camera_from_world_translation_m.x(), u.camera_from_world_translation_m.y(),
                     u.camera_from_world_translation_m.z()}}}}};
  if (kinematics == KinematicsModel::kAxes) {
    stddev["kinematics"] = {{"axis_skew_deg", u.axis_skew_deg}, {"axis_offset_m", u.axis_offset_m}};
  }
  return stddev;
}

std::optional<PanTilt> PanTiltOf(const Session& session, const SessionView& view) {
  switch (view.pose_form) {
    case SessionView::PoseForm::kSteps:
      return PanTilt{DegToRad(static_cast<double>(view.pan_steps) * session.pan_step_deg),
                     DegToRad(static_cast<double>(view.tilt_steps) * session.tilt_step_deg)};
    case SessionView::PoseForm::kDegrees:
      return PanTilt{DegToRad(view.pan_deg), DegToRad(view.tilt_deg)};
    case SessionView::PoseForm::kRigid:
      return std::nullopt;
  }
  return std::nullopt;
}

Rigid BaseFromRobot(const Session& session, const SessionView& view) {
  const auto angles = PanTiltOf(session, view);
  return angles ? BaseFromRobot(angles->pan_rad, angles->tilt_rad) : view.base_from_robot;
}

namespace {

// Reads a JSON document and checks its "format" member.
Result<json> ReadDocument(const std::string& file, const char* expected_format,
                          std::uint64_t max_bytes = json_io::kMaxJsonFileBytes) {
  auto doc = json_io::ReadFile(file, max_bytes);
  if (!doc) return doc.error();
  const std::string root = file + ": $";
  auto format = json_io::Member(*doc, "format", root);
  if (!format) return format.error();
  if (**format != expected_format) {
    return json_io::Invalid(root + ".format", std::string("\"") + expected_format + "\"", **format);
  }
  return doc;
}

}  // namespace

namespace {

// A scene session's scene.start: its intrinsics, camera_from_robot, the
// offset's length (0.1 mm to 1 m) and where that came from.
Status ReadSceneStart(const json& j, const std::string& root, Session* s) {
  auto scene = json_io::Member(j, "scene", root);
  if (!scene) return scene.error();
  auto start = json_io::Member(**scene, "start", root + ".scene");
  if (!start) return start.error();
  const std::string w = root + ".scene.start";
  Session::SceneStart out;
  auto intrinsics = json_io::Member(**start, "intrinsics", w);
  if (!intrinsics) return intrinsics.error();
  auto k = json_io::IntrinsicsFromJson(**intrinsics, w + ".intrinsics");
  if (!k) return k.error();
  out.intrinsics = *k;
  auto mount = json_io::Member(**start, "camera_from_robot", w);
  if (!mount) return mount.error();
  auto T = json_io::RigidFromJson(**mount, w + ".camera_from_robot");
  if (!T) return T.error();
  out.camera_from_robot = *T;
  auto length = json_io::Member(**start, "offset_m", w);
  if (!length) return length.error();
  auto L = json_io::NumberIn(**length, w + ".offset_m", 1e-4, 1);
  if (!L) return L.error();
  out.offset_m = *L;
  if (auto st = json_io::OptionalNumber(**start, "encoder_sigma_deg", w, 1e-6, 10,
                                        &out.encoder_sigma_deg);
      !st) {
    return st;
  }
  if ((*start)->contains("offset_from")) {
    auto from = json_io::String((**start)["offset_from"], w + ".offset_from");
    if (!from) return from.error();
    out.offset_from = *from;
  }
  if ((*start)->contains("kinematics")) {
    auto km = json_io::KinematicsFromJson((**start)["kinematics"], w + ".kinematics");
    if (!km) return km.error();
    out.kinematics = *km;
  }
  s->scene_start = out;
  return {};
}

}  // namespace

Result<Session> ReadSession(const fs::path& session_json) {
  const std::string file = session_json.string();
  auto doc = ReadDocument(file, kSessionFormat);
  if (!doc) return doc.error();
  const json& j = *doc;
  const std::string root = file + ": $";
  Session s;
  if (j.contains("created") && j["created"].is_string())
    s.created = j["created"].get<std::string>();
  auto chart = json_io::Member(j, "chart", root);
  if (!chart) return chart.error();
  auto c = json_io::ChartFromJson(**chart, root + ".chart");
  if (!c) return c.error();
  s.chart = *c;
  auto size = json_io::Member(j, "image_size", root);
  if (!size) return size.error();
  auto sz = json_io::ImageSizeFromJson(**size, root + ".image_size");
  if (!sz) return sz.error();
  s.image_size = *sz;
  // step_deg for both axes; an axis's own key, where given, for that axis.
  bool pan_step = false, tilt_step = false;
  for (auto [key, pan, tilt] :
       {std::tuple{"step_deg", true, true}, std::tuple{"pan_step_deg", true, false},
        std::tuple{"tilt_step_deg", false, true}}) {
    if (!j.contains(key)) continue;
    auto step = json_io::Number(j[key], root + "." + key);
    if (!step) return step.error();
    if (!(*step > 0)) return json_io::Invalid(root + "." + key, "a positive step size", j[key]);
    if (pan) s.pan_step_deg = *step;
    if (tilt) s.tilt_step_deg = *step;
    pan_step = pan_step || pan;
    tilt_step = tilt_step || tilt;
  }
  if (auto st = json_io::OptionalInteger(j, "frames_per_view", root, 1, kMaxFramesPerView,
                                         &s.frames_per_view);
      !st) {
    return st.error();
  }
  auto views = json_io::Member(j, "views", root);
  if (!views) return views.error();
  if (!(*views)->is_array() || (*views)->size() < 3) {
    return json_io::Invalid(root + ".views", "an array of at least 3 views", **views);
  }
  for (size_t i = 0; i < (*views)->size(); ++i) {
    auto v = ReadView((**views)[i], At(root + ".views", i));
    if (!v) return v.error();
    if (v->pose_form == SessionView::PoseForm::kSteps && !(pan_step && tilt_step)) {
      return MakeError(ErrorCode::kParse,
                       root + ".step_deg: missing (required by step positions; or pan_step_deg " +
                           "and tilt_step_deg)");
    }
    s.views.push_back(std::move(*v));
  }
  if (j.contains("target")) {
    if (j["target"] != "chart" && j["target"] != "scene") {
      return json_io::Invalid(root + ".target", "\"chart\" or \"scene\"", j["target"]);
    }
    if (j["target"] == "scene") s.target = Session::Target::kScene;
  }
  if (s.target == Session::Target::kScene) {
    if (Status st = ReadSceneStart(j, root, &s); !st) return st.error();
  }
  for (size_t i = 0; i < s.views.size() && s.target == Session::Target::kScene; ++i) {
    const SessionView& v = s.views[i];
    if (v.image.empty() || v.pose_form == SessionView::PoseForm::kRigid) {
      return MakeError(ErrorCode::kParse, At(root + ".views", i) +
                                              ": a scene's view needs an image and its pan and "
                                              "tilt (steps or degrees)");
    }
  }
  return s;
}

Status WriteSession(const Session& s, const fs::path& session_json) {
  json views = json::array();
  for (const auto& v : s.views) {
    json jv = json::object();
    switch (v.pose_form) {
      case SessionView::PoseForm::kSteps:
        jv["pan_steps"] = v.pan_steps;
        jv["tilt_steps"] = v.tilt_steps;
        break;
      case SessionView::PoseForm::kDegrees:
        jv["pan_deg"] = v.pan_deg;
        jv["tilt_deg"] = v.tilt_deg;
        break;
      case SessionView::PoseForm::kRigid:
        jv["base_from_robot"] = json_io::ToJson(v.base_from_robot);
        break;
    }
    if (!v.image.empty()) jv["image"] = v.image;
    if (v.settle_ms) jv["settle_ms"] = *v.settle_ms;
    if (!v.world.empty()) {
      json w = json::array(), im = json::array();
      for (size_t i = 0; i < v.world.size(); ++i) {
        w.push_back({v.world[i].x(), v.world[i].y(), v.world[i].z()});
        im.push_back({v.points[i].x(), v.points[i].y()});
      }
      jv["points"] = {{"world", w}, {"image", im}};
    }
    views.push_back(jv);
  }
  json doc = {{"format", kSessionFormat},
              {"created", s.created.empty() ? NowIso8601() : s.created},
              {"chart", json_io::ToJson(s.chart)},
              {"image_size", {s.image_size.width, s.image_size.height}},
              {"frames_per_view", s.frames_per_view},
              {"views", views}};
  if (s.target == Session::Target::kScene) {
    doc["target"] = "scene";
    if (s.scene_start) {
      const Session::SceneStart& start = *s.scene_start;
      doc["scene"] = {{"start",
                       {{"intrinsics", json_io::ToJson(start.intrinsics)},
                        {"camera_from_robot", json_io::ToJson(start.camera_from_robot)},
                        {"offset_m", start.offset_m},
                        {"offset_from", start.offset_from},
                        {"encoder_sigma_deg", start.encoder_sigma_deg},
                        {"kinematics", json_io::ToJson(start.kinematics)}}}};
    }
  }
  if (s.pan_step_deg == s.tilt_step_deg) {
    doc["step_deg"] = s.pan_step_deg;
  } else {
    doc["pan_step_deg"] = s.pan_step_deg;
    doc["tilt_step_deg"] = s.tilt_step_deg;
  }
  return WriteFileAtomically(session_json, doc.dump(2) + "\n");
}

namespace {

// One view's points: its measured `points`, or its chart found in its image.
Result<View> BuildView(const Session& session, size_t k, const fs::path& folder,
                       const ChartFinder& find, std::int64_t max_image_pixels) {
  const SessionView& sv = session.views[k];
  View v;
  v.base_from_robot = BaseFromRobot(session, sv);
  v.pan_tilt = PanTiltOf(session, sv);
  v.pose_exact = v.pan_tilt.has_value();
  if (!sv.world.empty()) {
    v.world = sv.world;
    v.image = sv.points;
    return v;
  }
  const fs::path path = folder / sv.image;
  const std::string label = "view " + std::to_string(k) + " (" + sv.image + ")";
  if (session.chart.type != Chart::Type::kChessboard) {
    return MakeError(ErrorCode::kInvalidArgument,
                     label +
                         ": a points chart cannot be detected in an image; give the "
                         "view's measured points");
  }
  if (!find) {
    return MakeError(ErrorCode::kInvalidArgument,
                     label +
                         ": this program does not read images; give the view's measured "
                         "points, or solve the session with pthead-calibrate");
  }
  std::error_code ec;
  if (!fs::exists(path, ec)) {
    return MakeError(ErrorCode::kNotFound, label + ": image file " + path.string() + " not found");
  }
  auto corners = find(path, session, max_image_pixels);
  if (!corners) return corners.error().With(label);
  v.world = session.chart.WorldPoints();
  v.image = *corners;
  return v;
}

}  // namespace

Result<Problem> BuildProblem(const Session& session, const fs::path& folder,
                             const ChartFinder& find, std::int64_t max_image_pixels) {
  if (session.target == Session::Target::kScene) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "a scene's session has no chart to solve for: solve it as a scene "
                     "(pthead-calibrate solve takes either)");
  }
  // Views are independent: detect them on all cores. A view of measured
  // points is built where it is, not on a thread (that costs more than it).
  std::vector<std::future<Result<View>>> views;
  for (size_t k = 0; k < session.views.size(); ++k) {
    const bool measured = !session.views[k].world.empty();
    views.push_back(std::async(measured ? std::launch::deferred : std::launch::async, BuildView,
                               std::cref(session), k, folder, std::cref(find), max_image_pixels));
  }
  Problem problem;
  problem.image_size = session.image_size;
  std::optional<Error> first_error;
  for (auto& f : views) {
    auto v = f.get();
    if (!v && !first_error) first_error = v.error();
    if (v) problem.views.push_back(std::move(*v));
  }
  if (first_error) return *first_error;
  return problem;
}

std::string CalibrationToJson(const CalibrationFile& result) {
  return CalibrationDocument(result).dump(2) + "\n";
}

Status WriteCalibration(const CalibrationFile& result, const fs::path& file) {
  return WriteFileAtomically(file, CalibrationToJson(result));
}

namespace {

// An optional array of numbers at j[key].
Status NumberList(const json& j, const char* key, const std::string& where,
                  std::vector<double>* out) {
  if (!j.contains(key)) return {};
  const std::string w = where + "." + key;
  if (!j[key].is_array()) return json_io::Invalid(w, "an array of numbers", j[key]);
  for (size_t i = 0; i < j[key].size(); ++i) {
    auto v = json_io::Number(j[key][i], At(w, i));
    if (!v) return v.error();
    out->push_back(*v);
  }
  return {};
}

// A rotation_deg / translation_m pair of sigmas, as CalibrationDocument writes it.
Status RigidSigmasFromJson(const json& j, const std::string& where, Eigen::Vector3d* rotation_deg,
                           Eigen::Vector3d* translation_m) {
  if (!j.is_object()) return json_io::Invalid(where, "an object", j);
  auto rot = json_io::Vector3(j.value("rotation_deg", json()), where + ".rotation_deg");
  if (!rot) return rot.error();
  auto tr = json_io::Vector3(j.value("translation_m", json()), where + ".translation_m");
  if (!tr) return tr.error();
  *rotation_deg = *rot;
  *translation_m = *tr;
  return {};
}

// The intrinsics, camera_from_robot and camera_from_world members of `j`:
// the solution's, or the initial estimate's. Without a `world` (a scene's
// calibration), camera_from_world is null, and the identity.
Status CalibrationFromJson(const json& j, const std::string& where, bool world, Calibration* c) {
  auto intrinsics = json_io::Member(j, "intrinsics", where);
  if (!intrinsics) return intrinsics.error();
  auto k = json_io::IntrinsicsFromJson(**intrinsics, where + ".intrinsics");
  if (!k) return k.error();
  c->intrinsics = *k;
  for (auto [key, out] : {std::pair{"camera_from_robot", &c->camera_from_robot},
                          std::pair{"camera_from_world", &c->camera_from_world}}) {
    auto m = json_io::Member(j, key, where);
    if (!m) return m.error();
    if (out == &c->camera_from_world && !world) {
      if (!(*m)->is_null()) {
        return json_io::Invalid(where + "." + key, "null (a scene's calibration has no world)",
                                **m);
      }
      *out = Rigid{};
      continue;
    }
    auto T = json_io::RigidFromJson(**m, where + "." + key);
    if (!T) return T.error();
    *out = *T;
  }
  return {};
}

Status StddevFromJson(const json& d, const std::string& dw, Uncertainty* u) {
  if (!d.is_object()) return json_io::Invalid(dw, "an object", d);
  for (auto [key, idx] : {std::pair{"ku", kKu}, std::pair{"kv", kKv}, std::pair{"u0", kU0},
                          std::pair{"v0", kV0}, std::pair{"skew", kSkewIdx}}) {
    if (!d.contains(key)) continue;
    auto v = json_io::Number(d[key], dw + "." + key);
    if (!v) return v.error();
    u->intrinsics[static_cast<size_t>(idx)] = *v;
  }
  std::vector<double> distortion;
  if (auto st = NumberList(d, "distortion", dw, &distortion); !st) return st;
  if (!distortion.empty()) {
    const int order[] = {kK1, kK2, kP1, kP2, kK3};
    if (distortion.size() != 5) {
      return json_io::Invalid(dw + ".distortion", "5 numbers (k1 k2 p1 p2 k3)", d["distortion"]);
    }
    for (size_t i = 0; i < 5; ++i) u->intrinsics[static_cast<size_t>(order[i])] = distortion[i];
  }
  if (d.contains("camera_from_robot")) {
    if (auto st = RigidSigmasFromJson(d["camera_from_robot"], dw + ".camera_from_robot",
                                      &u->camera_from_robot_rotation_deg,
                                      &u->camera_from_robot_translation_m);
        !st) {
      return st;
    }
  }
  if (d.contains("camera_from_world")) {
    if (auto st = RigidSigmasFromJson(d["camera_from_world"], dw + ".camera_from_world",
                                      &u->camera_from_world_rotation_deg,
                                      &u->camera_from_world_translation_m);
        !st) {
      return st;
    }
  }
  if (d.contains("kinematics")) {
    const json& k = d["kinematics"];
    const std::string kw = dw + ".kinematics";
    if (!k.is_object()) return json_io::Invalid(kw, "an object", k);
    for (auto [key, out] : {std::pair{"axis_skew_deg", &u->axis_skew_deg},
                            std::pair{"axis_offset_m", &u->axis_offset_m}}) {
      if (auto st = json_io::OptionalNumber(k, key, kw, 0, 1e9, out); !st) return st;
    }
  }
  return {};
}

// {"parameters": [names], "matrix": [[...]]}: known, distinct names and a
// symmetric matrix of their size with a non-negative diagonal.
Result<Covariance> CovarianceFromJson(const json& j, const std::string& where) {
  if (!j.is_object()) return json_io::Invalid(where, "an object", j);
  Covariance c;
  const std::vector<std::string>& known = CovarianceParameterNames();
  auto names = json_io::Member(j, "parameters", where);
  if (!names) return names.error();
  const std::string nw = where + ".parameters";
  if (!(*names)->is_array()) return json_io::Invalid(nw, "an array of parameter names", **names);
  for (size_t i = 0; i < (*names)->size(); ++i) {
    auto name = json_io::String((**names)[i], At(nw, i));
    if (!name) return name.error();
    if (std::find(known.begin(), known.end(), *name) == known.end() ||
        std::find(c.parameters.begin(), c.parameters.end(), *name) != c.parameters.end()) {
      return json_io::Invalid(At(nw, i), "a parameter name of docs/files.md, once", (**names)[i]);
    }
    c.parameters.push_back(*name);
  }
  auto matrix = json_io::Member(j, "matrix", where);
  if (!matrix) return matrix.error();
  const std::string mw = where + ".matrix";
  const auto n = static_cast<Eigen::Index>(c.parameters.size());
  const std::string shape = std::to_string(n) + " rows of " + std::to_string(n) + " numbers";
  if (!(*matrix)->is_array() || (*matrix)->size() != c.parameters.size()) {
    return json_io::Invalid(mw, shape, **matrix);
  }
  c.matrix.resize(n, n);
  for (Eigen::Index r = 0; r < n; ++r) {
    const json& row = (**matrix)[static_cast<size_t>(r)];
    const std::string rw = At(mw, static_cast<size_t>(r));
    if (!row.is_array() || row.size() != c.parameters.size()) {
      return json_io::Invalid(rw, shape, row);
    }
    for (Eigen::Index k = 0; k < n; ++k) {
      auto v = json_io::Number(row[static_cast<size_t>(k)], At(rw, static_cast<size_t>(k)));
      if (!v) return v.error();
      c.matrix(r, k) = *v;
    }
  }
  for (Eigen::Index r = 0; r < n; ++r) {
    if (c.matrix(r, r) < 0) return json_io::Invalid(mw, "a non-negative diagonal", **matrix);
    for (Eigen::Index k = 0; k < r; ++k) {
      if (std::abs(c.matrix(r, k) - c.matrix(k, r)) >
          1e-9 * std::sqrt(c.matrix(r, r) * c.matrix(k, k)) + 1e-300) {
        return json_io::Invalid(mw, "a symmetric matrix", **matrix);
      }
    }
  }
  return c;
}

}  // namespace

Result<CalibrationFile> ReadCalibration(const fs::path& path) {
  const std::string file = path.string();
  auto doc = ReadDocument(file, kCalibrationFormat, kMaxCalibrationBytes);
  if (!doc) return doc.error();
  return CalibrationFromDocument(*doc, file);
}

namespace {

// The steps of CalibrationFromDocument, in the order it reads the members;
// `root` is "FILE: $".

// camera.lens: {"focus": n, "zoom": n, "iris": n}, each optional.
Status ReadLens(const json& j, const std::string& root, std::map<std::string, double>* lens) {
  if (!j.contains("camera")) return {};
  const std::string where = root + ".camera";
  if (!j["camera"].is_object()) return json_io::Invalid(where, "an object", j["camera"]);
  if (!j["camera"].contains("lens")) return {};
  const json& l = j["camera"]["lens"];
  if (!l.is_object()) return json_io::Invalid(where + ".lens", "an object", l);
  if (auto st = json_io::NoMisspeltMembers(l, where + ".lens", {"focus", "zoom", "iris"}); !st) {
    return st;
  }
  for (const char* what : {"focus", "zoom", "iris"}) {
    if (!l.contains(what)) continue;
    auto v = json_io::NumberIn(l[what], where + ".lens." + what, -1e9, 1e9);
    if (!v) return v.error();
    (*lens)[what] = *v;
  }
  return {};
}

// created, session, frames_per_view, camera.lens, predicted_stddev and image_size.
Status ReadCalibrationHeader(const json& j, const std::string& root, CalibrationFile* r) {
  if (j.contains("created")) {
    auto created = json_io::String(j["created"], root + ".created");
    if (!created) return created.error();
    if (!IsIso8601(*created)) {
      return json_io::Invalid(root + ".created", "a UTC time as 2026-12-13T03:04:09.456Z",
                              j["created"]);
    }
    r->created = *created;
  }
  if (j.contains("session")) {
    auto session = json_io::String(j["session"], root + ".session");
    if (!session) return session.error();
    if (session->find('\0') != std::string::npos) {
      return json_io::Invalid(root + ".session", "a folder's path", j["session"]);
    }
    r->session = *session;
  }
  if (auto st = json_io::OptionalInteger(j, "frames_per_view", root, 1, kMaxFramesPerView,
                                         &r->frames_per_view);
      !st) {
    return st;
  }
  if (Status st = ReadLens(j, root, &r->lens); !st) return st;
  if (j.contains("quality") && !j["quality"].is_null()) {
    const json& q = j["quality"];
    const json verdict = q.is_object() ? q.value("verdict", json()) : json();
    if (verdict != "good" && verdict != "usable" && verdict != "poor") {
      return json_io::Invalid(root + ".quality.verdict", "\"good\", \"usable\" or \"poor\"",
                              verdict);
    }
    r->quality = q;
  }
  if (j.contains("halves") && !j["halves"].is_null()) {
    const json& h = j["halves"];
    const json verdict = h.is_object() ? h.value("verdict", json()) : json();
    if (verdict != "consistent" && verdict != "inconsistent" && verdict != "not compared") {
      return json_io::Invalid(root + ".halves.verdict",
                              "\"consistent\", \"inconsistent\" or \"not compared\"", verdict);
    }
    r->halves = h;
  }
  if (j.contains("target")) {
    if (j["target"] != "chart" && j["target"] != "scene") {
      return json_io::Invalid(root + ".target", "\"chart\" or \"scene\"", j["target"]);
    }
    if (j["target"] == "scene") {
      r->target = CalibrationFile::Target::kScene;
      auto scene = json_io::Member(j, "scene", root);
      if (!scene) return scene.error();
      if (!(*scene)->is_object()) return json_io::Invalid(root + ".scene", "an object", **scene);
      r->scene = **scene;
    }
  }
  if (j.contains("predicted_stddev") && !j["predicted_stddev"].is_null()) {
    Uncertainty predicted;
    if (auto st = StddevFromJson(j["predicted_stddev"], root + ".predicted_stddev", &predicted);
        !st) {
      return st;
    }
    r->predicted_stddev = predicted;
  }
  auto size = json_io::Member(j, "image_size", root);
  if (!size) return size.error();
  auto sz = json_io::ImageSizeFromJson(**size, root + ".image_size");
  if (!sz) return sz.error();
  r->image_size = *sz;
  return {};
}

// The calibration itself (intrinsics, transforms, kinematics) and rms_px,
// with the principal point within an image's size of the image.
Status ReadCalibrationCore(const json& j, const std::string& root, ImageSize size, bool world,
                           Solution* s) {
  if (auto st = CalibrationFromJson(j, root, world, &s->calibration); !st) return st;
  if (j.contains("kinematics")) {  // absent: the ideal kinematics, as before the axes model
    auto k = json_io::KinematicsFromJson(j["kinematics"], root + ".kinematics");
    if (!k) return k.error();
    s->calibration.kinematics = *k;
  }
  auto rms = json_io::Member(j, "rms_px", root);
  if (!rms) return rms.error();
  auto rv = json_io::NumberIn(**rms, root + ".rms_px", 0, kMaxRmsPx);
  if (!rv) return rv.error();
  s->report.rms_px = *rv;
  for (auto [value, key, extent] : {std::tuple{s->calibration.intrinsics.u0, "u0", size.width},
                                    std::tuple{s->calibration.intrinsics.v0, "v0", size.height}}) {
    if (value < -extent || value > 2.0 * extent) {
      return MakeError(ErrorCode::kParse,
                       root + ".intrinsics." + key + ": " + json_io::NumberText(value) +
                           " is more than an image's size outside the image (" +
                           std::to_string(size.width) + "x" + std::to_string(size.height) + ")");
    }
  }
  return {};
}

// per_view_rms_px, method, model, warnings and stddev.
Status ReadCalibrationReport(const json& j, const std::string& root, Solution* s) {
  if (auto st = NumberList(j, "per_view_rms_px", root, &s->report.per_view_rms_px); !st) return st;
  if (j.contains("method")) {
    auto m = json_io::String(j["method"], root + ".method");
    if (!m) return m.error();
    auto parsed = ParseMethod(*m);
    if (!parsed) return json_io::Invalid(root + ".method", MethodNames(), j["method"]);
    s->method = *parsed;
  }
  if (j.contains("model")) {
    auto m = json_io::String(j["model"], root + ".model");
    if (!m) return m.error();
    auto parsed = ParseCameraModel(*m);
    if (!parsed) return json_io::Invalid(root + ".model", CameraModelNames(), j["model"]);
    s->model = *parsed;
  }
  if (j.contains("warnings")) {
    const std::string w = root + ".warnings";
    if (!j["warnings"].is_array()) return json_io::Invalid(w, "an array of strings", j["warnings"]);
    for (size_t i = 0; i < j["warnings"].size(); ++i) {
      auto text = json_io::String(j["warnings"][i], At(w, i));
      if (!text) return text.error();
      s->report.warnings.push_back(*text);
    }
  }
  if (j.contains("stddev") && !j["stddev"].is_null()) {
    if (auto st = StddevFromJson(j["stddev"], root + ".stddev", &s->stddev); !st) return st;
    s->has_stddev = true;
  }
  return {};
}

// initial and solver; then the image noise of a file from before solver
// had it (the residuals' RMS per coordinate).
Status ReadCalibrationSolve(const json& j, const std::string& root, bool world, Solution* s) {
  if (j.contains("initial")) {
    const json& in = j["initial"];
    const std::string w = root + ".initial";
    if (!in.is_object()) return json_io::Invalid(w, "an object", in);
    if (auto st = CalibrationFromJson(in, w, world, &s->initial); !st) return st;
    if (auto st = json_io::OptionalNumber(in, "rms_px", w, 0, 1e12, &s->report.initial_rms_px);
        !st) {
      return st;
    }
  }
  if (j.contains("solver")) {
    const json& sv = j["solver"];
    const std::string w = root + ".solver";
    if (!sv.is_object()) return json_io::Invalid(w, "an object", sv);
    if (sv.contains("termination")) {
      auto t = json_io::String(sv["termination"], w + ".termination");
      if (!t) return t.error();
      s->report.termination = *t;
    }
    for (auto [key, out] : {std::pair{"iterations", &s->report.iterations},
                            std::pair{"cost_evaluations", &s->report.cost_evaluations}}) {
      if (auto st = json_io::OptionalInteger(sv, key, w, 0, 1'000'000'000, out); !st) return st;
    }
    if (auto st = json_io::OptionalNumber(sv, "solve_time_s", w, 0, 1e9, &s->report.solve_time_s);
        !st) {
      return st;
    }
    if (auto st =
            json_io::OptionalNumber(sv, "image_sigma_px", w, 0, 1e12, &s->report.image_sigma_px);
        !st) {
      return st;
    }
  }
  if (s->report.image_sigma_px == 0) s->report.image_sigma_px = s->report.rms_px / std::sqrt(2.0);
  return {};
}

// base_from_robot, pan_tilt_deg and covariance: each view's pose, and the
// covariance the sigmas come from.
Status ReadCalibrationViews(const json& j, const std::string& root, Solution* s) {
  if (j.contains("base_from_robot")) {
    const std::string w = root + ".base_from_robot";
    if (!j["base_from_robot"].is_array()) {
      return json_io::Invalid(w, "an array of transforms", j["base_from_robot"]);
    }
    for (size_t i = 0; i < j["base_from_robot"].size(); ++i) {
      auto T = json_io::RigidFromJson(j["base_from_robot"][i], At(w, i));
      if (!T) return T.error();
      s->base_from_robot.push_back(*T);
    }
  }
  if (j.contains("pan_tilt_deg")) {
    const std::string w = root + ".pan_tilt_deg";
    if (!j["pan_tilt_deg"].is_array()) {
      return json_io::Invalid(w, "an array of [pan, tilt] or null", j["pan_tilt_deg"]);
    }
    for (size_t i = 0; i < j["pan_tilt_deg"].size(); ++i) {
      const json& a = j["pan_tilt_deg"][i];
      if (a.is_null()) {
        s->pan_tilt.emplace_back();
        continue;
      }
      auto v = json_io::Vector2(a, At(w, i));
      if (!v) return v.error();
      s->pan_tilt.push_back(PanTilt{DegToRad(v->x()), DegToRad(v->y())});
    }
  }
  if (j.contains("covariance") && !j["covariance"].is_null()) {
    auto c = CovarianceFromJson(j["covariance"], root + ".covariance");
    if (!c) return c.error();
    s->stddev.covariance = std::move(*c);
  }
  return {};
}

}  // namespace

// Members pthead writes beyond the core are optional to a reader (an outside
// tool may leave them out), but read back whole where present: a restart
// never changes what calibration.get returns.
Result<CalibrationFile> CalibrationFromDocument(const json& j, std::string_view file) {
  const std::string root = std::string(file) + ": $";
  CalibrationFile r;
  Solution& s = r.solution;
  if (Status st = ReadCalibrationHeader(j, root, &r); !st) return st.error();
  const bool world = r.target == CalibrationFile::Target::kChart;
  if (Status st = ReadCalibrationCore(j, root, r.image_size, world, &s); !st) return st.error();
  if (Status st = ReadCalibrationReport(j, root, &s); !st) return st.error();
  if (Status st = ReadCalibrationSolve(j, root, world, &s); !st) return st.error();
  if (Status st = ReadCalibrationViews(j, root, &s); !st) return st.error();
  return r;
}

}  // namespace pthead::calib
