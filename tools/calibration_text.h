// How ptheadctl and pthead-calibrate print a calibration (calibration.json's
// members, docs/files.md): the same lines in both, each value rounded to its
// sigma (two significant digits of the sigma).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace pthead::tools {

// "1400.8 +- 4.3": the value to the sigma's second significant digit; with
// no sigma (0 or absent), `plain_digits` decimals.
inline std::string WithSigma(double value, double sigma, int plain_digits) {
  char text[96];
  if (!(sigma > 0) || !std::isfinite(sigma)) {
    std::snprintf(text, sizeof text, "%.*f", plain_digits, value);
    return text;
  }
  const int digits = std::clamp(1 - static_cast<int>(std::floor(std::log10(sigma))), 0, 12);
  std::snprintf(text, sizeof text, "%.*f +- %.*f", digits, value, digits, sigma);
  return text;
}

// A rotation matrix (rows of a JSON [[...], [...], [...]]) as a rotation
// vector in degrees: the axis times the angle.
inline std::vector<double> RotationVectorDeg(const nlohmann::json& R) {
  auto r = [&](size_t i, size_t j) { return R.at(i).at(j).get<double>(); };
  const double w[3] = {r(2, 1) - r(1, 2), r(0, 2) - r(2, 0), r(1, 0) - r(0, 1)};
  const double s = 0.5 * std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
  const double c = 0.5 * (r(0, 0) + r(1, 1) + r(2, 2) - 1.0);
  const double angle = std::atan2(s, c);
  double axis[3] = {0, 0, 0};
  if (s > 1e-6) {
    for (int i = 0; i < 3; ++i) axis[i] = w[i] / (2 * s);
  } else if (c < 0) {
    // Near a half turn: the axis from the diagonal (R = 2 a a^T - I), its
    // signs from the largest component's row.
    size_t m = 0;
    for (size_t i = 1; i < 3; ++i) {
      if (r(i, i) > r(m, m)) m = i;
    }
    const double am = std::sqrt(std::max(0.0, 0.5 * (r(m, m) + 1.0)));
    for (size_t i = 0; i < 3; ++i) axis[i] = i == m ? am : 0.5 * (r(m, i) + r(i, m)) / (2 * am);
  }
  const double deg = angle * 180.0 / 3.14159265358979323846;
  return {axis[0] * deg, axis[1] * deg, axis[2] * deg};
}

// The verdict and its reasons (calibration.json `quality`), where given.
inline void PrintQuality(const nlohmann::json& c) {
  const nlohmann::json q = c.value("quality", nlohmann::json());
  if (!q.is_object()) return;
  std::printf("verdict:      %s\n", q.value("verdict", "").c_str());
  for (const nlohmann::json& r : q.value("reasons", nlohmann::json::array())) {
    if (r.is_string()) std::printf("              %s\n", r.get<std::string>().c_str());
  }
  // A planned calibration's halves, compared (calibration.json `halves`).
  const nlohmann::json h = c.value("halves", nlohmann::json());
  if (!h.is_object()) return;
  const std::string verdict = h.value("verdict", "");
  if (verdict == "not compared") {
    const nlohmann::json why = h.value("reasons", nlohmann::json::array());
    std::printf("halves:       not compared: %s\n",
                !why.empty() && why[0].is_string() ? why[0].get<std::string>().c_str() : "");
    return;
  }
  std::printf(
      "halves:       %s: the even and the odd views solved apart differ by a factor of "
      "%.2f against their sigmas (at most %.2f)\n",
      verdict.c_str(), h.value("factor", 0.0), h.value("max_factor", 0.0));
}

// A scene calibration's counts (calibration.json `scene`), where given.
inline void PrintScene(const nlohmann::json& c) {
  const nlohmann::json s = c.value("scene", nlohmann::json());
  if (!s.is_object()) return;
  const nlohmann::json grid = s.value("grid", nlohmann::json::array());
  const nlohmann::json span = s.value("span_deg", nlohmann::json::array());
  std::printf("scene:        %d views", s.value("views", 0));
  if (grid.size() == 2 && span.size() == 2) {
    std::printf(" (%d x %d over +-%g deg of pan and +-%g of tilt)", grid[0].get<int>(),
                grid[1].get<int>(), span[0].get<double>(), span[1].get<double>());
  }
  std::printf(", %d tracks, %.0f features a view, %.1f%% inliers\n", s.value("tracks", 0),
              s.value("features_per_view", 0.0), 100 * s.value("inlier_share", 0.0));
  std::printf("              the offset's length %.4f m held, from %s\n", s.value("offset_m", 0.0),
              s.value("offset_from", "").c_str());
  if (s.contains("reference") && s["reference"].is_string()) {
    std::printf("              the checks' reference: %s (verify --scene compares with it)\n",
                s["reference"].get<std::string>().c_str());
  }
}

inline void PrintCalibrationBody(const nlohmann::json& c) {
  using nlohmann::json;
  PrintQuality(c);
  PrintScene(c);
  const json& in = c.at("intrinsics");
  const json sd = c.value("stddev", json());
  const bool sigmas = sd.is_object();
  auto sigma = [&](const char* key) {
    return sigmas && sd.contains(key) && sd[key].is_number() ? sd[key].get<double>() : 0.0;
  };
  std::printf("rms:          %.4f px", c.value("rms_px", 0.0));
  if (c.contains("per_view_rms_px") && !c["per_view_rms_px"].empty()) {
    std::printf(" (per view");
    for (const json& r : c["per_view_rms_px"]) std::printf(" %.4f", r.get<double>());
    std::printf(")");
  }
  std::printf("\n");
  for (const char* k : {"ku", "kv", "u0", "v0"}) {
    std::printf("%-14s%s px\n", (std::string(k) + ":").c_str(),
                WithSigma(in.at(k).get<double>(), sigma(k), 3).c_str());
  }
  // Skew and each distortion term, where estimated (a sigma) or not zero.
  const double skew = in.value("skew", 0.0);
  if (skew != 0 || sigma("skew") > 0) {
    std::printf("skew:         %s px\n", WithSigma(skew, sigma("skew"), 4).c_str());
  }
  const json distortion = in.value("distortion", json::array());
  const json sd_distortion = sigmas ? sd.value("distortion", json::array()) : json::array();
  static const char* kTerms[] = {"k1", "k2", "p1", "p2", "k3"};
  for (size_t i = 0; i < 5 && i < distortion.size(); ++i) {
    const double v = distortion[i].get<double>();
    const double s = i < sd_distortion.size() ? sd_distortion[i].get<double>() : 0.0;
    if (v != 0 || s > 0) {
      std::printf("%-14s%s\n", (std::string(kTerms[i]) + ":").c_str(), WithSigma(v, s, 5).c_str());
    }
  }
  auto transform = [&](const char* name, const char* label) {
    const json& T = c.at(name);
    if (T.is_null()) {  // a scene's calibration has no world
      std::printf("%s\n  none: calibrated on the scene, without a chart\n", label);
      return;
    }
    const json ts = sigmas ? sd.value(name, json()) : json();
    const std::vector<double> r = RotationVectorDeg(T.at("R"));
    std::printf("%s\n  rotation (deg):   ", label);
    for (size_t i = 0; i < 3; ++i) {
      const double s = ts.is_object() ? ts["rotation_deg"][i].get<double>() : 0.0;
      std::printf("%s%s", i ? ", " : "", WithSigma(r[i], s, 4).c_str());
    }
    std::printf("\n  translation (m):  ");
    for (size_t i = 0; i < 3; ++i) {
      const double s = ts.is_object() ? ts["translation_m"][i].get<double>() : 0.0;
      std::printf("%s%s", i ? ", " : "", WithSigma(T["t"][i].get<double>(), s, 5).c_str());
    }
    std::printf("\n");
  };
  transform("camera_from_robot", "camera_from_robot (hand-eye)");
  transform("camera_from_world", "camera_from_world (view 0)");
  const json k = c.value("kinematics", json::object());
  if (k.value("model", "") == "axes") {
    const json ks = sigmas ? sd.value("kinematics", json::object()) : json::object();
    auto ks_of = [&](const char* key) { return ks.value(key, 0.0); };
    std::printf("kinematics:   axes, tilt axis skew %s deg, offset %s m\n",
                WithSigma(k.value("axis_skew_deg", 0.0), ks_of("axis_skew_deg"), 4).c_str(),
                WithSigma(k.value("axis_offset_m", 0.0), ks_of("axis_offset_m"), 5).c_str());
  } else {
    std::printf("kinematics:   ideal\n");
  }
  if (!sigmas) std::printf("sigmas:       none (a singular covariance)\n");
  for (const json& w : c.value("warnings", json::array())) {
    if (w.is_string()) std::printf("warning:      %s\n", w.get<std::string>().c_str());
  }
}

}  // namespace pthead::tools
