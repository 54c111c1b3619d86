#include "pthead/daemon/config.h"

#include <tuple>

#include "pthead/calib/files.h"
#include "pthead/calib/json_io.h"
#include "pthead/calib/solver.h"

namespace pthead::daemon {

namespace json_io = calib::json_io;
using nlohmann::json;

namespace {

Status OptionalString(const json& j, const char* key, const std::string& where, std::string* out) {
  if (!j.contains(key)) return {};
  auto s = json_io::String(j[key], where + "." + key);
  if (!s) return s.error();
  *out = *s;
  return {};
}

Status OneOf(const std::string& value, std::initializer_list<const char*> allowed,
             const std::string& where) {
  std::string list;
  for (const char* a : allowed) {
    if (value == a) return {};
    list += (list.empty() ? "" : ", ") + std::string("\"") + a + "\"";
  }
  return MakeError(ErrorCode::kParse,
                   where + ": expected one of " + list + ", got \"" + value + "\"");
}

Result<std::optional<std::array<double, 2>>> Range(const json& j, const char* key,
                                                   const std::string& where) {
  if (!j.contains(key)) return std::optional<std::array<double, 2>>();
  const json& r = j[key];
  const std::string w = where + "." + key;
  if (!r.is_array() || r.size() != 2) return json_io::Invalid(w, "[min, max] in degrees", r);
  auto lo = json_io::Number(r[0], w + "[0]");
  if (!lo) return lo.error();
  auto hi = json_io::Number(r[1], w + "[1]");
  if (!hi) return hi.error();
  if (!(*lo < *hi)) return json_io::Invalid(w, "min below max", r);
  return std::optional<std::array<double, 2>>(std::array<double, 2>{*lo, *hi});
}

}  // namespace

Result<std::vector<Motion>> MotionsFromJson(const json& j, const std::string& where) {
  // The paper's method needs two motions about different axes at least.
  if (!j.is_array() || j.size() < 2 || j.size() > 64) {
    return json_io::Invalid(where, "an array of 2 to 64 motions", j);
  }
  std::vector<Motion> motions;
  for (size_t k = 0; k < j.size(); ++k) {
    const std::string w = where + "[" + std::to_string(k) + "]";
    if (!j[k].is_object()) return json_io::Invalid(w, "an object like {\"pan_deg\": 5}", j[k]);
    if (auto st = json_io::OnlyKnownMembers(j[k], w, {"pan_deg", "tilt_deg"}); !st) {
      return st.error();
    }
    Motion m;
    if (auto st = json_io::OptionalNumber(j[k], "pan_deg", w, -90, 90, &m.pan_deg); !st) {
      return st.error();
    }
    if (auto st = json_io::OptionalNumber(j[k], "tilt_deg", w, -90, 90, &m.tilt_deg); !st) {
      return st.error();
    }
    if (m.pan_deg == 0 && m.tilt_deg == 0) {
      return json_io::Invalid(w, "a motion: pan_deg or tilt_deg not 0", j[k]);
    }
    motions.push_back(m);
  }
  return motions;
}

namespace {

// One reader a section, each refusing members it does not know.

Status ReadPanTilt(const json& p, const std::string& w, PanTiltConfig* c) {
  if (auto st = json_io::OnlyKnownMembers(
          p, w,
          {"driver", "device", "baud", "unit_id", "reply_timeout_ms", "profile_timeout_ms",
           "reset_timeout_ms", "move_timeout_ms", "speed_deg_s", "accel_deg_s2", "hold_power",
           "encoder_sigma_steps", "repeat_sigma_steps"});
      !st) {
    return st;
  }
  if (auto st = OptionalString(p, "driver", w, &c->driver); !st) return st.error();
  if (auto st = OneOf(c->driver, {"sim", "serial"}, w + ".driver"); !st) return st.error();
  if (auto st = OptionalString(p, "device", w, &c->serial.device); !st) return st.error();
  if (p.contains("baud")) {
    auto b = json_io::Integer(p["baud"], w + ".baud");
    if (!b) return b.error();
    if (*b != 9600 && *b != 19200 && *b != 38400 && *b != 57600 && *b != 115200) {
      return json_io::Invalid(w + ".baud", "9600, 19200, 38400, 57600 or 115200", p["baud"]);
    }
    c->serial.baud = static_cast<int>(*b);
  }
  for (auto [key, lo, hi, out] :
       {std::tuple{"unit_id", 0, 127, &c->serial.unit_id},
        std::tuple{"reply_timeout_ms", 10, 60000, &c->serial.reply_timeout_ms},
        std::tuple{"profile_timeout_ms", 10, 600000, &c->serial.profile_timeout_ms},
        std::tuple{"reset_timeout_ms", 10, 600000, &c->serial.reset_timeout_ms},
        std::tuple{"move_timeout_ms", 100, 600000, &c->move_timeout_ms}}) {
    if (auto st = json_io::OptionalInteger(p, key, w, lo, hi, out); !st) return st.error();
  }
  for (auto [key, out, hi] : {std::tuple{"speed_deg_s", &c->speed_deg_s, 360.0},
                              std::tuple{"accel_deg_s2", &c->accel_deg_s2, 3600.0}}) {
    if (p.contains(key)) {
      double v = 0;
      if (auto st = json_io::OptionalNumber(p, key, w, 0.01, hi, &v); !st) return st.error();
      *out = v;
    }
  }
  for (auto [key, out] : {std::pair{"encoder_sigma_steps", &c->encoder_sigma_steps},
                          std::pair{"repeat_sigma_steps", &c->repeat_sigma_steps}}) {
    if (auto st = json_io::OptionalNumber(p, key, w, 0.01, 1000, out); !st) return st.error();
  }
  if (Status st = json_io::OptionalNamed(p, "hold_power", w, drivers::kHoldSettingNames,
                                         &c->serial.hold_power);
      !st) {
    return st;
  }
  if (c->speed_deg_s.has_value() != c->accel_deg_s2.has_value()) {
    return MakeError(ErrorCode::kParse,
                     w + ": give both \"speed_deg_s\" and \"accel_deg_s2\", or neither");
  }
  if (c->driver == "serial" && c->serial.device.empty()) {
    return MakeError(ErrorCode::kParse, w + ".device: missing (required by the serial driver)");
  }
  return {};
}

Status ReadCamera(const json& cam, const std::string& w, CameraConfig* c) {
  if (auto st = json_io::OnlyKnownMembers(
          cam, w,
          {"driver", "device", "device_id", "address", "trigger", "pixel_format", "width", "height",
           "buffers", "max_pixels", "fps", "exposure_us", "exposure_auto", "gain", "latency_ms",
           "focus"});
      !st) {
    return st;
  }
  for (auto [key, out] : {std::pair{"driver", &c->driver}, std::pair{"device", &c->device},
                          std::pair{"device_id", &c->device_id}, std::pair{"address", &c->address},
                          std::pair{"trigger", &c->trigger}}) {
    if (auto st = OptionalString(cam, key, w, out); !st) return st.error();
  }
  if (auto st = OneOf(c->driver, {"sim", "v4l2", "aravis"}, w + ".driver"); !st) {
    return st.error();
  }
  if (auto st = OneOf(c->trigger, {"auto", "software", "free"}, w + ".trigger"); !st) {
    return st.error();
  }
  drivers::CameraSettings& cs = c->settings;
  if (auto st = OptionalString(cam, "pixel_format", w, &cs.pixel_format); !st) return st.error();
  for (auto [key, out, hi] :
       {std::tuple{"width", &cs.width, 65535L}, std::tuple{"height", &cs.height, 65535L},
        std::tuple{"buffers", &cs.buffers, 32L}}) {
    if (auto st = json_io::OptionalInteger(cam, key, w, std::string_view(key) == "buffers" ? 2 : 1,
                                           hi, out);
        !st) {
      return st.error();
    }
  }
  int max_pixels = static_cast<int>(cs.max_pixels);
  if (auto st = json_io::OptionalInteger(cam, "max_pixels", w, 1, INT32_MAX, &max_pixels); !st) {
    return st.error();
  }
  cs.max_pixels = max_pixels;
  if ((cs.width > 0) != (cs.height > 0)) {
    return MakeError(ErrorCode::kParse, w + ": give both \"width\" and \"height\", or neither");
  }
  if (auto st = json_io::OptionalNumber(cam, "fps", w, 0.1, 1000, &cs.fps); !st) return st.error();
  for (auto [key, out, hi] :
       {std::tuple{"exposure_us", &cs.exposure_us, 1e7}, std::tuple{"gain", &cs.gain, 1e4},
        std::tuple{"latency_ms", &cs.latency_ms, 1e4}}) {
    if (cam.contains(key)) {
      double v = 0;
      if (auto st = json_io::OptionalNumber(cam, key, w, 0, hi, &v); !st) return st.error();
      *out = v;
    }
  }
  if (auto st = json_io::OptionalBool(cam, "exposure_auto", w, &cs.exposure_auto); !st) {
    return st.error();
  }
  if (cam.contains("focus")) {
    int focus = 0;
    if (auto st = json_io::OptionalInteger(cam, "focus", w, 0, 1 << 20, &focus); !st) {
      return st.error();
    }
    cs.focus = focus;
  }
  if (c->driver == "v4l2" && c->device.empty()) {
    return MakeError(ErrorCode::kParse, w + ".device: missing (required by the v4l2 driver)");
  }
  if (c->driver == "aravis" && c->device_id.empty() && c->address.empty()) {
    return MakeError(ErrorCode::kParse,
                     w + ": an aravis camera needs \"device_id\" or \"address\"");
  }
  return {};
}

Status ReadLimits(const json& l, const std::string& w, LimitsConfig* c) {
  if (auto st = json_io::OnlyKnownMembers(l, w, {"pan_deg", "tilt_deg"}); !st) return st;
  auto pan = Range(l, "pan_deg", w);
  if (!pan) return pan.error();
  auto tilt = Range(l, "tilt_deg", w);
  if (!tilt) return tilt.error();
  *c = {*pan, *tilt};
  return {};
}

// sequence.method and sequence.model, parsed into their enums here, once.
Status ReadSolveChoices(const json& q, const std::string& w, SequenceConfig* c) {
  std::string method(calib::ToString(c->method));
  if (auto st = OptionalString(q, "method", w, &method); !st) return st.error();
  const auto parsed_method = calib::ParseMethod(method);
  if (!parsed_method) {
    return MakeError(ErrorCode::kParse,
                     w + ".method: expected " + calib::MethodNames() + ", got \"" + method + "\"");
  }
  c->method = *parsed_method;
  std::string model(calib::ToString(c->model));
  if (auto st = OptionalString(q, "model", w, &model); !st) return st.error();
  const auto parsed_model = calib::ParseCameraModel(model);
  if (!parsed_model) {
    return MakeError(ErrorCode::kParse, w + ".model: expected one of " + calib::CameraModelNames() +
                                            ", got \"" + model + "\"");
  }
  c->model = *parsed_model;
  return {};
}

Status ReadSequence(const json& q, const std::string& w, SequenceConfig* c) {
  if (auto st = json_io::OnlyKnownMembers(
          q, w,
          {"motions", "settle_ms", "frame_timeout_ms", "frames_per_view", "method", "model",
           "approach", "approach_deg", "settle", "settle_px", "settle_max_ms"});
      !st) {
    return st;
  }
  if (q.contains("motions")) {
    auto m = MotionsFromJson(q["motions"], w + ".motions");
    if (!m) return m.error();
    c->motions = *m;
  }
  if (auto st = json_io::OptionalInteger(q, "settle_ms", w, 0, 60000, &c->settle_ms); !st) {
    return st.error();
  }
  if (auto st = json_io::OptionalInteger(q, "frame_timeout_ms", w, 10, 60000, &c->frame_timeout_ms);
      !st) {
    return st.error();
  }
  if (auto st = json_io::OptionalInteger(q, "frames_per_view", w, 1, calib::kMaxFramesPerView,
                                         &c->frames_per_view);
      !st) {
    return st.error();
  }
  if (auto st = OptionalString(q, "settle", w, &c->settle); !st) return st.error();
  if (c->settle != "time" && c->settle != "vision") {
    return MakeError(ErrorCode::kParse,
                     w + ".settle: expected \"time\" or \"vision\", got \"" + c->settle + "\"");
  }
  if (auto st = json_io::OptionalNumber(q, "settle_px", w, 0.001, 10, &c->settle_px); !st) {
    return st.error();
  }
  if (auto st = json_io::OptionalInteger(q, "settle_max_ms", w, 0, 60000, &c->settle_max_ms); !st) {
    return st.error();
  }
  if (q.contains("approach")) {
    if (!q["approach"].is_boolean()) {
      return MakeError(ErrorCode::kParse,
                       w + ".approach: expected true or false, got " + q["approach"].dump());
    }
    c->approach = q["approach"].get<bool>();
  }
  if (auto st = json_io::OptionalNumber(q, "approach_deg", w, 0.01, 10, &c->approach_deg); !st) {
    return st.error();
  }
  return ReadSolveChoices(q, w, c);
}

Status ReadCalibration(const json& k, const std::string& w, CalibrationConfig* c) {
  if (auto st = json_io::OnlyKnownMembers(k, w, {"kinematics", "scene"}); !st) return st;
  if (k.contains("scene")) {
    const json& scene = k["scene"];
    const std::string sw = w + ".scene";
    if (!scene.is_object()) return json_io::Invalid(sw, "an object", scene);
    if (auto st = json_io::OnlyKnownMembers(scene, sw, {"focal_px", "offset_m"}); !st) return st;
    if (scene.contains("focal_px")) {
      double f = 0;
      if (auto st = json_io::OptionalNumber(scene, "focal_px", sw, 1, 1e6, &f); !st) return st;
      c->scene_focal_px = f;
    }
    if (scene.contains("offset_m")) {
      auto v = json_io::Vector3(scene["offset_m"], sw + ".offset_m");
      if (!v) return v.error();
      if (!(v->norm() > 1e-4 && v->norm() < 1)) {
        return json_io::Invalid(sw + ".offset_m",
                                "[x, y, z] metres, the camera's centre in the robot frame, "
                                "0.1 mm to 1 m from where the axes cross",
                                scene["offset_m"]);
      }
      c->scene_offset_m = *v;
    }
  }
  std::string name(calib::ToString(c->kinematics));
  if (auto st = OptionalString(k, "kinematics", w, &name); !st) return st.error();
  auto model = calib::ParseKinematicsModel(name);
  if (!model) {
    return MakeError(
        ErrorCode::kParse,
        w + ".kinematics: expected " + calib::KinematicsModelNames() + ", got \"" + name + "\"");
  }
  c->kinematics = *model;
  return {};
}

Status ReadQuality(const json& q, const std::string& w, calib::QualityOptions* c) {
  if (auto st = json_io::OnlyKnownMembers(
          q, w, {"range_m", "good_px", "poor_px", "good_deg", "poor_deg"});
      !st) {
    return st;
  }
  for (auto [key, lo, hi, out] : {std::tuple{"range_m", 0.01, 1e6, &c->range_m},
                                  std::tuple{"good_px", 1e-6, 1e6, &c->good_px},
                                  std::tuple{"poor_px", 1e-6, 1e6, &c->poor_px},
                                  std::tuple{"good_deg", 1e-9, 180.0, &c->good_deg},
                                  std::tuple{"poor_deg", 1e-9, 180.0, &c->poor_deg}}) {
    if (auto st = json_io::OptionalNumber(q, key, w, lo, hi, out); !st) return st;
  }
  if (c->poor_px < c->good_px || c->poor_deg < c->good_deg) {
    return MakeError(ErrorCode::kParse, w + ": a poor threshold below its good one (poor_px " +
                                            json_io::NumberText(c->poor_px) + ", good_px " +
                                            json_io::NumberText(c->good_px) + "; poor_deg " +
                                            json_io::NumberText(c->poor_deg) + ", good_deg " +
                                            json_io::NumberText(c->good_deg) + ")");
  }
  return {};
}

Status ReadServer(const json& sv, const std::string& w, ServerConfig* c) {
  if (auto st = json_io::OnlyKnownMembers(
          sv, w,
          {"max_clients", "max_clients_per_user", "reserved_clients", "line_timeout_ms",
           "max_queued_kib", "socket_group", "readonly_group"});
      !st) {
    return st;
  }
  if (auto st = json_io::OptionalInteger(sv, "max_clients", w, 1, 1024, &c->max_clients); !st) {
    return st.error();
  }
  if (auto st = json_io::OptionalInteger(sv, "max_queued_kib", w, 64, 1 << 20, &c->max_queued_kib);
      !st) {
    return st.error();
  }
  if (auto st = json_io::OptionalInteger(sv, "max_clients_per_user", w, 1, 1024,
                                         &c->max_clients_per_user);
      !st) {
    return st.error();
  }
  if (auto st = json_io::OptionalInteger(sv, "reserved_clients", w, 0, c->max_clients - 1,
                                         &c->reserved_clients);
      !st) {
    return st.error();
  }
  if (auto st =
          json_io::OptionalInteger(sv, "line_timeout_ms", w, 100, 600000, &c->line_timeout_ms);
      !st) {
    return st.error();
  }
  for (auto [key, out] : {std::pair{"socket_group", &c->socket_group},
                          std::pair{"readonly_group", &c->readonly_group}}) {
    if (auto st = OptionalString(sv, key, w, out); !st) return st.error();
  }
  return {};
}

// Section `key` of `j`, when present, read by `read` into *out.
template <typename T>
Status Section(const json& j, const char* key, const std::string& root,
               Status (*read)(const json&, const std::string&, T*), T* out) {
  if (!j.contains(key)) return {};
  const std::string w = root + "." + key;
  if (!j[key].is_object()) return json_io::Invalid(w, "an object", j[key]);
  return read(j[key], w, out);
}

}  // namespace

Result<Config> LoadConfig(const std::string& file) {
  auto doc = json_io::ReadFile(file);
  if (!doc) return doc.error();
  const json& j = *doc;
  const std::string root = file + ": $";
  if (!j.is_object()) return json_io::Invalid(root, "an object", j);
  if (auto st = json_io::OnlyKnownMembers(
          j, root,
          {"socket", "state_dir", "log_level", "chart", "pan_tilt", "camera", "limits", "sequence",
           "calibration", "quality", "server", "sim"});
      !st) {
    return st.error();
  }
  Config c;
  for (auto [key, out] : {std::pair{"socket", &c.socket}, std::pair{"state_dir", &c.state_dir},
                          std::pair{"log_level", &c.log_level}}) {
    if (auto st = OptionalString(j, key, root, out); !st) return st.error();
  }
  if (auto st =
          OneOf(c.log_level, {"trace", "debug", "info", "warn", "error"}, root + ".log_level");
      !st) {
    return st.error();
  }
  auto chart = json_io::Member(j, "chart", root);
  if (!chart) return chart.error();
  if (auto st = json_io::OnlyKnownMembers(**chart, root + ".chart",
                                          {"type", "inner_corners", "square_size_m", "points"});
      !st) {
    return st.error();
  }
  auto ch = json_io::ChartFromJson(**chart, root + ".chart");
  if (!ch) return ch.error();
  c.chart = *ch;
  for (const Status& st : {Section(j, "pan_tilt", root, ReadPanTilt, &c.pan_tilt),
                           Section(j, "camera", root, ReadCamera, &c.camera),
                           Section(j, "limits", root, ReadLimits, &c.limits),
                           Section(j, "sequence", root, ReadSequence, &c.sequence),
                           Section(j, "calibration", root, ReadCalibration, &c.calibration),
                           Section(j, "quality", root, ReadQuality, &c.quality),
                           Section(j, "server", root, ReadServer, &c.server)}) {
    if (!st) return st.error();
  }
  auto sim = sim::SimConfigFromJson(j, file);
  if (!sim) return sim.error();
  c.sim = *sim;
  if (j.contains("sim")) {
    if (auto st = OptionalString(j["sim"], "serve_ptu", root + ".sim", &c.sim_serve_ptu); !st) {
      return st.error();
    }
  }
  if (c.camera.driver == "sim" && c.pan_tilt.driver == "serial" && c.sim_serve_ptu.empty()) {
    return MakeError(ErrorCode::kParse,
                     root +
                         ".camera.driver: a simulated camera needs the simulated head: set "
                         "pan_tilt.driver to \"sim\", or sim.serve_ptu to the serial device");
  }
  return c;
}

}  // namespace pthead::daemon
