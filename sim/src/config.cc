#include "pthead/sim/config.h"

#include <optional>
#include <tuple>

#include "pthead/calib/json_io.h"
#include "pthead/names.h"

namespace pthead::sim {

namespace json_io = calib::json_io;

namespace {

// Member `key` of `parent`, an object of `known` members only (a typo must
// not silently keep a default); an empty one when absent.
Result<const nlohmann::json*> Object(const nlohmann::json& parent, const char* key,
                                     const std::string& where,
                                     std::initializer_list<std::string_view> known) {
  static const nlohmann::json kEmpty = nlohmann::json::object();
  if (!parent.contains(key)) return &kEmpty;
  if (!parent[key].is_object())
    return json_io::Invalid(where + "." + key, "an object", parent[key]);
  if (auto st = json_io::OnlyKnownMembers(parent[key], where + "." + key, known); !st) {
    return st.error();
  }
  return &parent[key];
}

// {"pan": [min, max], "tilt": [min, max]} in steps, either optional, onto *out.
Status StepLimitsFromJson(const nlohmann::json& parent, const char* key, const std::string& where,
                          drivers::StepLimits* out) {
  auto limits = Object(parent, key, where, {"pan", "tilt"});
  if (!limits) return limits.error();
  const nlohmann::json& l = **limits;
  const std::string lw = where + "." + key;
  for (auto [axis, lo, hi] : {std::tuple{"pan", &out->pan_min, &out->pan_max},
                              std::tuple{"tilt", &out->tilt_min, &out->tilt_max}}) {
    if (!l.contains(axis)) continue;
    const nlohmann::json& pair = l[axis];
    if (!pair.is_array() || pair.size() != 2 || !pair[0].is_number_integer() ||
        !pair[1].is_number_integer() || pair[0].get<long>() > 0 || pair[1].get<long>() < 0) {
      return json_io::Invalid(lw + "." + axis, "[min, max] steps with min <= 0 <= max", pair);
    }
    *lo = pair[0].get<long>();
    *hi = pair[1].get<long>();
  }
  return {};
}

Status PanTiltFromJson(const nlohmann::json& j, const std::string& w, SimPanTiltConfig* c) {
  for (auto [key, profile] : {std::pair{"pan", &c->pan}, std::pair{"tilt", &c->tilt}}) {
    auto axis = Object(j, key, w, {"speed_steps_s", "accel_steps_s2"});
    if (!axis) return axis.error();
    const std::string aw = w + "." + key;
    if (auto st =
            json_io::OptionalNumber(**axis, "speed_steps_s", aw, 1, 1e6, &profile->speed_steps_s);
        !st)
      return st;
    if (auto st =
            json_io::OptionalNumber(**axis, "accel_steps_s2", aw, 1, 1e8, &profile->accel_steps_s2);
        !st)
      return st;
  }
  if (Status st = StepLimitsFromJson(j, "limits", w, &c->limits); !st) return st;
  struct NumKey {
    const char* key;
    double lo, hi;
    double* out;
  };
  for (const NumKey& k : {NumKey{"settle_ms", 0, 10000, &c->settle_ms},
                          NumKey{"settle_amplitude_deg", 0, 5, &c->settle_amplitude_deg},
                          NumKey{"settle_frequency_hz", 0.1, 1000, &c->settle_frequency_hz},
                          NumKey{"backlash_steps", 0, 1000, &c->backlash_steps},
                          NumKey{"axis_skew_deg", -10, 10, &c->axis_skew_deg}}) {
    if (auto st = json_io::OptionalNumber(j, k.key, w, k.lo, k.hi, k.out); !st) return st;
  }
  // step_deg for both axes; an axis's own key overrides it.
  double step_deg = c->step.pan_deg;
  if (auto st = json_io::OptionalNumber(j, "step_deg", w, 1e-5, 1.0, &step_deg); !st) return st;
  c->step = {step_deg, step_deg};
  for (auto [key, out] : {std::pair{"pan_step_deg", &c->step.pan_deg},
                          std::pair{"tilt_step_deg", &c->step.tilt_deg}}) {
    if (auto st = json_io::OptionalNumber(j, key, w, 1e-5, 1.0, out); !st) return st;
  }
  if (j.contains("tilt_axis_offset_m")) {
    auto v = json_io::Vector3(j["tilt_axis_offset_m"], w + ".tilt_axis_offset_m");
    if (!v) return v.error();
    c->tilt_axis_offset_m = *v;
  }
  auto faults = Object(j, "faults", w, {"stall_fraction"});
  if (!faults) return faults.error();
  return json_io::OptionalNumber(**faults, "stall_fraction", w + ".faults", 0, 1,
                                 &c->stall_fraction);
}

Status CameraFromJson(const nlohmann::json& j, const std::string& w, SimCameraConfig* c) {
  if (auto st = json_io::OptionalNumber(j, "fps", w, 0.1, 1000, &c->fps); !st) return st;
  if (auto st = json_io::OptionalNumber(j, "exposure_ms", w, 0.01, 10000, &c->exposure_ms); !st)
    return st;
  if (c->exposure_ms * 1e-3 > 1.0 / c->fps) {
    return MakeError(ErrorCode::kParse,
                     w + ".exposure_ms: an exposure cannot be longer than the frame period");
  }
  if (auto st = json_io::OptionalInteger(j, "buffers", w, 1, 32, &c->buffers); !st) return st;
  if (auto st = json_io::OptionalInteger(j, "motion_samples", w, 1, 64, &c->motion_samples); !st)
    return st;
  auto lens = Object(j, "lens", w, {"focus", "zoom", "iris"});
  if (!lens) return lens.error();
  for (const char* what : {"focus", "zoom", "iris"}) {
    if (!(*lens)->contains(what)) continue;
    double value = 0;
    if (auto st = json_io::OptionalNumber(**lens, what, w + ".lens", -1e9, 1e9, &value); !st)
      return st;
    c->lens.push_back({what, "sim.camera.lens." + std::string(what), value});
  }
  auto faults =
      Object(j, "faults", w,
             {"drop_every", "stop_after_frames", "unplug_after_frames", "replug_after_ms"});
  if (!faults) return faults.error();
  for (auto [key, max, out] :
       {std::tuple{"drop_every", 1000000, &c->drop_every},
        std::tuple{"stop_after_frames", 1000000000, &c->stop_after_frames},
        std::tuple{"unplug_after_frames", 1000000000, &c->unplug_after_frames},
        std::tuple{"replug_after_ms", 1000000, &c->replug_after_ms}}) {
    if (auto st = json_io::OptionalInteger(**faults, key, w + ".faults", 0, max, out); !st)
      return st;
  }
  return {};
}

Status FirmwareFromJson(const nlohmann::json& j, const std::string& w, FirmwareConfig* c) {
  if (auto st = json_io::OptionalNumber(j, "reset_s", w, 0, 600, &c->reset_s); !st) return st;
  for (auto [key, lo, hi, out] :
       {std::tuple{"power_up_ms", 0, 600000, &c->power_up_ms},
        std::tuple{"unit_id", 0, 127, &c->unit_id},
        std::tuple{"detent_steps", 1, 1000, &c->detent_steps},
        std::tuple{"min_speed_steps_s", 0, 1000000, &c->min_speed_steps_s},
        std::tuple{"max_speed_steps_s", 1, 1000000, &c->max_speed_steps_s},
        std::tuple{"profile_change_ms", 0, 60000, &c->profile_change_ms}}) {
    if (auto st = json_io::OptionalInteger(j, key, w, lo, hi, out); !st) return st;
  }
  if (Status st =
          json_io::OptionalNamed(j, "limit_mode", w, drivers::kLimitModeNames, &c->limit_mode);
      !st) {
    return st;
  }
  if (Status st =
          json_io::OptionalNamed(j, "hold_power", w, drivers::kHoldPowerNames, &c->hold_power);
      !st) {
    return st;
  }
  if (j.contains("user_limits")) {
    drivers::StepLimits user = c->unit.limits;
    if (Status st = StepLimitsFromJson(j, "user_limits", w, &user); !st) return st;
    c->user_limits = user;
  }
  for (auto [key, out] : {std::pair{"start_slaved", &c->start_slaved},
                          std::pair{"reset_on_power_up", &c->reset_on_power_up},
                          std::pair{"continuous_pan", &c->continuous_pan}}) {
    if (Status st = json_io::OptionalBool(j, key, w, out); !st) return st;
  }
  auto faults = Object(
      j, "faults", w,
      {"drop_every", "corrupt_every", "delay_ms", "hang_up_after", "replug_after_ms", "delay_reply",
       "lose_sync_at_move", "reset_narrows_steps", "pending", "power_cycle_after", "power_off_ms"});
  if (!faults) return faults.error();
  const std::string fw = w + ".faults";
  for (auto [key, out] : {std::pair{"drop_every", &c->faults.drop_every},
                          std::pair{"corrupt_every", &c->faults.corrupt_every},
                          std::pair{"delay_ms", &c->faults.delay_ms},
                          std::pair{"hang_up_after", &c->faults.hang_up_after},
                          std::pair{"replug_after_ms", &c->faults.replug_after_ms},
                          std::pair{"delay_reply", &c->faults.delay_reply},
                          std::pair{"lose_sync_at_move", &c->faults.lose_sync_at_move},
                          std::pair{"reset_narrows_steps", &c->faults.reset_narrows_steps},
                          std::pair{"power_cycle_after", &c->faults.power_cycle_after},
                          std::pair{"power_off_ms", &c->faults.power_off_ms}}) {
    if (auto st = json_io::OptionalInteger(**faults, key, fw, 0, 1000000, out); !st) return st;
  }
  if ((*faults)->contains("pending")) {
    auto pending = json_io::String((**faults)["pending"], fw + ".pending");
    if (!pending) return pending.error();
    if (pending->size() > 64 || pending->find_first_of(" \r\n") != std::string::npos) {
      return json_io::Invalid(fw + ".pending", "a half-sent command (no delimiter)", *pending);
    }
    c->faults.pending = *pending;
  }
  return {};
}

// sim's scene: image_size, intrinsics, camera_from_robot, base_from_world.
Status SceneFromJson(const nlohmann::json& sim, const std::string& s, Scene* scene) {
  if (sim.contains("image_size")) {
    auto size = json_io::ImageSizeFromJson(sim["image_size"], s + ".image_size");
    if (!size) return size.error();
    scene->image_size = *size;
  }
  if (sim.contains("intrinsics")) {
    if (auto st = json_io::OnlyKnownMembers(sim["intrinsics"], s + ".intrinsics",
                                            {"ku", "kv", "u0", "v0", "skew", "distortion"});
        !st) {
      return st.error();
    }
    auto k = json_io::IntrinsicsFromJson(sim["intrinsics"], s + ".intrinsics");
    if (!k) return k.error();
    scene->intrinsics = *k;
  }
  for (auto [key, target] : {std::pair{"camera_from_robot", &scene->camera_from_robot},
                             std::pair{"base_from_world", &scene->base_from_world}}) {
    if (!sim.contains(key)) continue;
    if (auto st = json_io::OnlyKnownMembers(sim[key], s + "." + key, {"R", "t"}); !st) {
      return st.error();
    }
    auto T = json_io::RigidFromJson(sim[key], s + "." + key);
    if (!T) return T.error();
    *target = *T;
  }
  return {};
}

// sim.scene: the surroundings the camera sees instead of the chart.
Status SurroundingsFromJson(const nlohmann::json& sim, const std::string& s,
                            std::optional<Surroundings>* out) {
  if (!sim.contains("scene")) return {};
  auto scene = Object(sim, "scene", s, {"surroundings", "texture", "seed", "moving_fraction"});
  if (!scene) return scene.error();
  const nlohmann::json& j = **scene;
  const std::string w = s + ".scene";
  enum class Kind { kNear, kFar };
  static constexpr pthead::Named<Kind> kKinds[] = {{Kind::kNear, "near"}, {Kind::kFar, "far"}};
  static constexpr pthead::Named<Texture> kTextures[] = {{Texture::kDetailed, "detailed"},
                                                         {Texture::kBlank, "blank"},
                                                         {Texture::kRepetitive, "repetitive"}};
  Kind kind = Kind::kNear;
  Texture texture = Texture::kDetailed;
  int seed = 1;
  double moving = 0;
  if (auto st = json_io::OptionalNamed(j, "surroundings", w, kKinds, &kind); !st) return st;
  if (auto st = json_io::OptionalNamed(j, "texture", w, kTextures, &texture); !st) return st;
  if (auto st = json_io::OptionalInteger(j, "seed", w, 0, 1000000000, &seed); !st) return st;
  if (auto st = json_io::OptionalNumber(j, "moving_fraction", w, 0, 1, &moving); !st) return st;
  const auto seeded = static_cast<std::uint64_t>(seed);
  *out = kind == Kind::kNear ? NearSurroundings(seeded, moving) : FarSurroundings(seeded, moving);
  (*out)->texture = texture;
  return {};
}

// sim.render, each member within its range.
Status RenderFromJson(const nlohmann::json& sim, const std::string& s, RenderOptions* out) {
  if (!sim.contains("render")) return {};
  auto render =
      Object(sim, "render", s,
             {"blur_sigma_px", "noise_sigma", "dot_radius_m", "supersampling", "bit_depth"});
  if (!render) return render.error();
  const nlohmann::json& r = **render;
  const std::string rw = s + ".render";
  for (auto [key, target, lo, hi] : {std::tuple{"blur_sigma_px", &out->blur_sigma_px, 0.0, 20.0},
                                     std::tuple{"noise_sigma", &out->noise_sigma, 0.0, 0.5},
                                     std::tuple{"dot_radius_m", &out->dot_radius_m, 1e-4, 0.1}}) {
    if (auto st = json_io::OptionalNumber(r, key, rw, lo, hi, target); !st) return st.error();
  }
  if (auto st = json_io::OptionalInteger(r, "supersampling", rw, 1, 32, &out->supersampling); !st) {
    return st.error();
  }
  if (auto st = json_io::OptionalInteger(r, "bit_depth", rw, 8, 16, &out->bit_depth); !st) {
    return st.error();
  }
  if (out->bit_depth != 8 && out->bit_depth != 16) {
    return json_io::Invalid(rw + ".bit_depth", "8 or 16", r["bit_depth"]);
  }
  return {};
}

// sim's devices: pan_tilt, camera and firmware, on one time_scale.
Status DevicesFromJson(const nlohmann::json& sim, const std::string& s, SimConfig* out) {
  double time_scale = 1.0;
  if (auto st = json_io::OptionalNumber(sim, "time_scale", s, 0.01, 1000, &time_scale); !st)
    return st.error();
  auto pan_tilt = Object(sim, "pan_tilt", s,
                         {"pan", "tilt", "limits", "settle_ms", "settle_amplitude_deg",
                          "settle_frequency_hz", "backlash_steps", "axis_skew_deg", "step_deg",
                          "pan_step_deg", "tilt_step_deg", "tilt_axis_offset_m", "faults"});
  if (!pan_tilt) return pan_tilt.error();
  if (auto st = PanTiltFromJson(**pan_tilt, s + ".pan_tilt", &out->pan_tilt); !st) {
    return st.error();
  }
  auto camera = Object(sim, "camera", s,
                       {"fps", "exposure_ms", "buffers", "motion_samples", "lens", "faults"});
  if (!camera) return camera.error();
  if (auto st = CameraFromJson(**camera, s + ".camera", &out->camera); !st) return st.error();
  auto firmware =
      Object(sim, "firmware", s,
             {"reset_s", "power_up_ms", "unit_id", "profile_change_ms", "start_slaved",
              "reset_on_power_up", "limit_mode", "user_limits", "continuous_pan", "hold_power",
              "detent_steps", "min_speed_steps_s", "max_speed_steps_s", "faults"});
  if (!firmware) return firmware.error();
  out->firmware.unit = out->pan_tilt;  // user limits default to the unit's
  if (auto st = FirmwareFromJson(**firmware, s + ".firmware", &out->firmware); !st) {
    return st.error();
  }
  out->pan_tilt.time_scale = time_scale;
  out->camera.time_scale = time_scale;
  out->firmware.unit = out->pan_tilt;
  return {};
}

}  // namespace

Result<SimConfig> SimConfigFromJson(const nlohmann::json& config, std::string_view where) {
  const std::string root = std::string(where) + ": $";
  if (!config.is_object()) return json_io::Invalid(root, "an object", config);
  SimConfig out;
  if (config.contains("chart")) {
    auto chart = json_io::ChartFromJson(config["chart"], root + ".chart");
    if (!chart) return chart.error();
    out.scene.chart = *chart;
  }
  if (!config.contains("sim")) return out;
  auto sim_object =
      Object(config, "sim", root,
             {"image_size", "intrinsics", "camera_from_robot", "base_from_world", "render",
              "time_scale", "pan_tilt", "camera", "firmware", "serve_ptu", "scene"});
  if (!sim_object) return sim_object.error();
  const nlohmann::json& sim = **sim_object;
  const std::string s = root + ".sim";
  if (Status st = SceneFromJson(sim, s, &out.scene); !st) return st.error();
  if (Status st = RenderFromJson(sim, s, &out.render); !st) return st.error();
  if (Status st = DevicesFromJson(sim, s, &out); !st) return st.error();
  if (Status st = SurroundingsFromJson(sim, s, &out.camera.surroundings); !st) return st.error();
  return out;
}

}  // namespace pthead::sim
