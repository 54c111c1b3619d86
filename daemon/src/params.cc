// The typed decoders of the methods' params (docs/protocol.md): each names
// the member and what it must be, as -32602 (kInvalidArgument).
#include "params.h"

#include <cmath>
#include <cstdio>
#include <string>

#include "pthead/calib/planning.h"
#include "pthead/json_io.h"

namespace pthead::daemon {

using nlohmann::json;

Error BadParams(const std::string& message) {
  return MakeError(ErrorCode::kInvalidArgument, message);
}

// Refuses members a method does not know: a typo must not be ignored.
Status OnlyKnown(const json& params, std::initializer_list<std::string_view> known) {
  const auto unknown = json_io::FirstUnknownMember(params, known);
  if (!unknown) return {};
  return BadParams(
      "unknown parameter \"" + unknown->name + "\"" +
      (unknown->nearest.empty() ? "" : "; did you mean \"" + unknown->nearest + "\"?") +
      (known.size() == 0 ? std::string("; this method takes none")
                         : "; this method takes " + json_io::NameList(known)));
}

namespace {

// json_io's errors (kParse, for files) as a request's (kInvalidArgument),
// their message kept: "params.views: expected an integer from 3 to 16, got 20".
Error AsBadParams(const Error& e) { return BadParams(e.message); }

}  // namespace

Result<std::optional<double>> OptNumber(const json& params, const char* key) {
  if (!params.contains(key)) return std::optional<double>();
  auto v = json_io::Number(params[key], json_io::MemberPath("params", key));
  if (!v) return AsBadParams(v.error());
  return std::optional<double>(*v);
}

// An optional integer member within [lo, hi], into *out when present.
Status IntegerIn(const json& params, const char* key, long lo, long hi, int* out) {
  if (Status s = json_io::OptionalInteger(params, key, "params", lo, hi, out); !s) {
    return AsBadParams(s.error());
  }
  return {};
}

Status NumberIn(const json& params, const char* key, double lo, double hi, const char* units,
                double* out) {
  auto v = OptNumber(params, key);
  if (!v) return v.error();
  if (!*v) return {};
  if (!(**v >= lo && **v <= hi)) {
    char text[160];
    std::snprintf(text, sizeof text, "%s must be from %g to %g%s%s", key, lo, hi, *units ? " " : "",
                  units);
    return BadParams(text);
  }
  *out = **v;
  return {};
}

// calibration.plan's and a planned calibrate's parameters onto `plan`.
Status ReadPlanParams(const json& params, PlanSpec* plan) {
  // frames_per_view itself is read as the run's (PlanFor): given, it fixes the plan's.
  plan->frames_free = !params.contains("frames_per_view");
  // 3 at least: a session has at least 3 views (files.md).
  if (Status s = IntegerIn(params, "views", 3, 16, &plan->views); !s) return s;
  auto max_seconds = OptNumber(params, "max_seconds");
  if (!max_seconds) return max_seconds.error();
  if (*max_seconds) {
    if (!(**max_seconds > 0 && **max_seconds <= 3600)) {
      return BadParams("max_seconds must be a number of seconds above 0, at most 3600");
    }
    plan->max_seconds = **max_seconds;
  }
  if (params.contains("objective")) {
    const json& v = params["objective"];
    auto o = v.is_string() ? calib::ParseObjective(v.get<std::string>()) : std::nullopt;
    if (!o) {
      return BadParams("objective must be " + calib::ObjectiveNames() + ", got " + v.dump());
    }
    plan->objective = *o;
  }
  auto sigma = OptNumber(params, "image_sigma_px");
  if (!sigma) return sigma.error();
  if (*sigma) {
    if (!(**sigma > 0 && **sigma <= 10)) {
      return BadParams("image_sigma_px must be a number of pixels above 0, at most 10");
    }
    plan->image_sigma_px = **sigma;
  }
  return {};
}

Result<std::optional<long>> OptSteps(const json& params, const char* key) {
  if (!params.contains(key)) return std::optional<long>();
  const json& v = params[key];
  if (!v.is_number_integer()) {
    return BadParams(std::string(key) + " must be an integer number of steps, got " + v.dump());
  }
  if (v.get<double>() > 1e9 || v.get<double>() < -1e9) {
    return BadParams(std::string(key) + " " + v.dump() +
                     " is out of range (-1000000000 to 1000000000 steps)");
  }
  return std::optional<long>(v.get<long>());
}

Result<bool> OptBool(const json& params, const char* key, bool fallback) {
  if (!params.contains(key)) return fallback;
  if (!params[key].is_boolean()) {
    return BadParams(std::string(key) + " must be true or false, got " + params[key].dump());
  }
  return params[key].get<bool>();
}

// A list of `n` finite numbers, each within +-`bound`, at params[key].
Result<Eigen::VectorXd> Numbers(const json& params, const char* key, size_t n, double bound,
                                const char* what) {
  const json& v = params[key];
  bool ok = v.is_array() && v.size() == n;
  Eigen::VectorXd out(static_cast<Eigen::Index>(n));
  for (size_t i = 0; ok && i < n; ++i) {
    ok = v[i].is_number() && std::isfinite(v[i].get<double>()) &&
         std::abs(v[i].get<double>()) <= bound;
    if (ok) out(static_cast<Eigen::Index>(i)) = v[i].get<double>();
  }
  if (!ok) return BadParams(std::string(key) + " must be " + what + ", got " + v.dump());
  return out;
}

}  // namespace pthead::daemon
