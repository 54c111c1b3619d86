// How pthead-calibrate compare and ptheadctl calibration compare print a
// comparison (the JSON of docs/files.md, "Comparison"), and the exit code
// its verdict gives.
#pragma once

#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "verification_text.h"

namespace pthead::tools {

inline int ComparisonExit(const nlohmann::json& c) {
  return c.value("consistent", false) ? 0 : kExitWorseThanExpected;
}

inline void PrintComparison(const nlohmann::json& c, const std::string& a, const std::string& b) {
  std::printf("compared:     %s\n              %s\n", a.c_str(), b.c_str());
  const double factor = c.value("factor", 0.0), most = c.value("max_factor", 0.0);
  const int dof = c.value("dof", 0);
  if (c.value("consistent", false)) {
    std::printf("verdict:      consistent (factor %.2f over %d degrees of freedom, at most %.2f)\n",
                factor, dof, most);
  } else {
    std::printf(
        "verdict:      inconsistent: factor %.2f over %d degrees of freedom, above %.2f. They "
        "differ more than their sigmas allow: the lens was refocused or the camera moved on its "
        "mount between them, or one is wrong (its step size, its views)\n",
        factor, dof, most);
  }
  auto part = [](const char* name, const nlohmann::json& p, const char* format) {
    const nlohmann::json none = nlohmann::json::object();
    const nlohmann::json& d = p.is_object() ? p : none;
    std::printf(format, name, d.value("rms", 0.0), d.value("max", 0.0),
                d.value("predicted_rms", 0.0), d.value("factor", 0.0), d.value("dof", 0));
  };
  const nlohmann::json r = c.value("fitted_rotation_deg", nlohmann::json::array({0, 0, 0}));
  std::printf(
      "projection:   a point at %g m, the second camera turned [%.4f %.4f %.4f] deg to fit\n",
      c.value("range_m", 0.0), r[0].get<double>(), r[1].get<double>(), r[2].get<double>());
  part("", c["projection"],
       "%s              %.4f px RMS, at most %.4f px; predicted %.4f px: factor %.2f (%d dof)\n");
  const nlohmann::json pan = c.value("pan_deg", nlohmann::json::array({0, 0}));
  const nlohmann::json tilt = c.value("tilt_deg", nlohmann::json::array({0, 0}));
  std::printf("pointing:     pan %.1f..%.1f deg, tilt %.1f..%.1f deg\n", pan[0].get<double>(),
              pan[1].get<double>(), tilt[0].get<double>(), tilt[1].get<double>());
  part(
      "", c["pointing"],
      "%s              %.5f deg RMS, at most %.5f deg; predicted %.5f deg: factor %.2f (%d dof)\n");
}

}  // namespace pthead::tools
