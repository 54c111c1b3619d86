#include "pthead/sim/config.h"

#include "pthead/calib/json_io.h"

namespace pthead::sim {

namespace json_io = calib::json_io;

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
  const nlohmann::json& sim = config["sim"];
  const std::string s = root + ".sim";
  if (!sim.is_object()) return json_io::Invalid(s, "an object", sim);
  if (sim.contains("image_size")) {
    auto size = json_io::ImageSizeFromJson(sim["image_size"], s + ".image_size");
    if (!size) return size.error();
    out.scene.image_size = *size;
  }
  if (sim.contains("intrinsics")) {
    auto k = json_io::IntrinsicsFromJson(sim["intrinsics"], s + ".intrinsics");
    if (!k) return k.error();
    out.scene.intrinsics = *k;
  }
  for (auto [key, target] : {std::pair{"camera_from_robot", &out.scene.camera_from_robot},
                             std::pair{"base_from_world", &out.scene.base_from_world}}) {
    if (!sim.contains(key)) continue;
    auto T = json_io::RigidFromJson(sim[key], s + "." + key);
    if (!T) return T.error();
    *target = *T;
  }
  if (sim.contains("render")) {
    const nlohmann::json& r = sim["render"];
    const std::string rw = s + ".render";
    if (!r.is_object()) return json_io::Invalid(rw, "an object", r);
    for (auto [key, target, lo, hi] :
         {std::tuple{"blur_sigma_px", &out.render.blur_sigma_px, 0.0, 20.0},
          std::tuple{"noise_sigma", &out.render.noise_sigma, 0.0, 0.5}}) {
      if (!r.contains(key)) continue;
      auto v = json_io::Number(r[key], rw + "." + key);
      if (!v) return v.error();
      if (*v < lo || *v > hi) {
        return json_io::Invalid(rw + "." + key,
                                "a number from " + std::to_string(lo) + " to " + std::to_string(hi),
                                r[key]);
      }
      *target = *v;
    }
    for (auto [key, target] : {std::pair{"supersampling", &out.render.supersampling},
                               std::pair{"bit_depth", &out.render.bit_depth}}) {
      if (!r.contains(key)) continue;
      auto v = json_io::Integer(r[key], rw + "." + key);
      if (!v) return v.error();
      *target = static_cast<int>(*v);
    }
    if (out.render.bit_depth != 8 && out.render.bit_depth != 16) {
      return json_io::Invalid(rw + ".bit_depth", "8 or 16", r["bit_depth"]);
    }
    if (out.render.supersampling < 1 || out.render.supersampling > 32) {
      return json_io::Invalid(rw + ".supersampling", "1 to 32", r["supersampling"]);
    }
  }
  return out;
}

}  // namespace pthead::sim
