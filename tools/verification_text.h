// How ptheadctl verify and pthead-calibrate verify print a verification
// (the JSON of docs/calibration.md), and the exit code its verdict gives.
#pragma once

#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

namespace pthead::tools {

// The exit code of a verification that finds the calibration worse than expected.
inline constexpr int kExitWorseThanExpected = 4;  // ptheadctl has 3 for no daemon

// ok, or a scene's reference recorded: 0.
inline int VerdictExit(const nlohmann::json& v) {
  const std::string verdict = v.value("verdict", "");
  return verdict == "ok" || verdict == "reference" ? 0 : kExitWorseThanExpected;
}

inline void PrintSessionPaths(const nlohmann::json& v) {
  for (const char* key : {"session_path", "report_path"}) {
    if (v.contains(key) && v[key].is_string()) {
      std::printf("%-14s%s\n",
                  key[0] == 's' ? "session:" : "report:", v[key].get<std::string>().c_str());
    }
  }
}

// A check on the scene (verify {"target": "scene"}): its verdict and the
// estimated change, or the reference it recorded.
inline void PrintSceneCheck(const nlohmann::json& v) {
  const std::string verdict = v.value("verdict", "");
  if (verdict == "reference") {
    std::printf(
        "verdict:      reference recorded: the scene at %zu poses as the calibration sees it; "
        "the next check compares with it\n",
        v.value("features", nlohmann::json::array()).size());
  } else {
    const double factor = v.value("factor", 0.0), change = v.value("change_factor", 0.0);
    const double tolerance = v.value("tolerance", 0.0);
    if (verdict == "ok") {
      std::printf("verdict:      ok (factor %.2f, change factor %.2f, at most %.2f)\n", factor,
                  change, tolerance);
    } else {
      std::printf(
          "verdict:      changed: factor %.2f, change factor %.2f, above %.2f. The camera "
          "turned on its mount or the lens was refocused: calibrate again\n",
          factor, change, tolerance);
    }
    const nlohmann::json& c = v["change"];
    auto pair = [&](const char* key) {
      std::printf("change %-7s%+.3f +- %.3f px\n", key, c[key][0].get<double>(),
                  c[key][1].get<double>());
    };
    for (const char* key : {"ku", "kv", "u0", "v0"}) pair(key);
    const nlohmann::json& turn = c["camera_turn_deg"];
    std::printf("camera turn   x %+.4f +- %.4f, y %+.4f +- %.4f, z %+.4f +- %.4f deg\n",
                turn[0][0].get<double>(), turn[0][1].get<double>(), turn[1][0].get<double>(),
                turn[1][1].get<double>(), turn[2][0].get<double>(), turn[2][1].get<double>());
    std::printf("features:     %.3f px rms moved, noise %.3f px a coordinate\n",
                v.value("rms_px", 0.0), v.value("sigma_px", 0.0));
  }
  for (const nlohmann::json& w : v.value("warnings", nlohmann::json::array())) {
    if (w.is_string()) std::printf("warning:      %s\n", w.get<std::string>().c_str());
  }
  PrintSessionPaths(v);
}

inline void PrintVerification(const nlohmann::json& v) {
  const double factor = v.value("factor", 0.0), tolerance = v.value("tolerance", 0.0);
  if (v.value("verdict", "") == "ok") {
    std::printf("verdict:      ok (factor %.2f, at most %.2f)\n", factor, tolerance);
  } else {
    std::printf(
        "verdict:      worse than expected: factor %.2f, above %.2f. The camera may have moved "
        "on its mount, or the model does not fit the head (its step size, its axes): calibrate "
        "again\n",
        factor, tolerance);
  }
  std::printf("rms:          %.3f px, expected %.3f px (image noise %.3f px a coordinate)\n",
              v.value("rms_px", 0.0), v.value("expected_rms_px", 0.0),
              v.value("image_sigma_px", 0.0));
  int k = 0;
  for (const nlohmann::json& view : v.value("views", nlohmann::json::array())) {
    std::printf(
        "view %-2d       pan %7.3f deg, tilt %7.3f deg: rms %.3f px (expected %.3f), max "
        "%.3f px, %d points\n",
        k++, view.value("pan_deg", 0.0), view.value("tilt_deg", 0.0), view.value("rms_px", 0.0),
        view.value("expected_rms_px", 0.0), view.value("max_px", 0.0), view.value("points", 0));
  }
  for (const nlohmann::json& w : v.value("warnings", nlohmann::json::array())) {
    if (w.is_string()) std::printf("warning:      %s\n", w.get<std::string>().c_str());
  }
  PrintSessionPaths(v);
}

}  // namespace pthead::tools
