// The typed decoders of the methods' params (docs/protocol.md), shared by
// the service's handlers. Each refuses with kInvalidArgument (-32602) and a
// sentence naming the member and what it must be.
#pragma once

#include <Eigen/Core>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "pthead/daemon/planner.h"
#include "pthead/result.h"

namespace pthead::daemon {

// kInvalidArgument with `message`.
Error BadParams(const std::string& message);

// Refuses members a method does not know (a typo must not be ignored),
// naming the nearest known one and those the method takes.
Status OnlyKnown(const nlohmann::json& params, std::initializer_list<std::string_view> known);

// An optional finite number.
Result<std::optional<double>> OptNumber(const nlohmann::json& params, const char* key);

// An optional integer member within [lo, hi], into *out when present.
Status IntegerIn(const nlohmann::json& params, const char* key, long lo, long hi, int* out);

// An optional number within [lo, hi] (in `units`, "" for none), into *out
// when present.
Status NumberIn(const nlohmann::json& params, const char* key, double lo, double hi,
                const char* units, double* out);

// An optional whole number of steps, within +-1e9.
Result<std::optional<long>> OptSteps(const nlohmann::json& params, const char* key);

// An optional true or false; `fallback` when absent.
Result<bool> OptBool(const nlohmann::json& params, const char* key, bool fallback);

// A list of `n` finite numbers, each within +-`bound`, at params[key];
// `what` says what it must be ("[u, v], two finite numbers of pixels").
Result<Eigen::VectorXd> Numbers(const nlohmann::json& params, const char* key, size_t n,
                                double bound, const char* what);

// calibration.plan's and a planned calibrate's parameters (views,
// max_seconds, objective, image_sigma_px; frames_per_view's presence) onto
// `plan`.
Status ReadPlanParams(const nlohmann::json& params, PlanSpec* plan);

}  // namespace pthead::daemon
