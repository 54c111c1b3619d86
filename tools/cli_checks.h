// Checks for the tools' numeric options that CLI11's own let through: a
// double option takes "nan", "inf" and "1e400", and CLI::PositiveNumber
// passes NaN.
#pragma once

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <string>

namespace pthead::tools {

// A finite number.
inline const CLI::Validator kFinite(
    [](std::string& text) -> std::string {
      errno = 0;
      char* end = nullptr;
      const double v = std::strtod(text.c_str(), &end);
      if (end == text.c_str() || *end != '\0') return "not a number: " + text;
      if (errno == ERANGE || !std::isfinite(v)) return "not a finite number: " + text;
      return "";
    },
    "FINITE");

// A finite number above 0.
inline const CLI::Validator kPositive(
    [](std::string& text) -> std::string {
      const double v = std::strtod(text.c_str(), nullptr);
      return v > 0 && std::isfinite(v) ? "" : "must be a number above 0, got " + text;
    },
    "POSITIVE");

}  // namespace pthead::tools
