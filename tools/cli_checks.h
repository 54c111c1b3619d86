// What the command-line tools share: checks for numeric options that
// CLI11's own let through (a double option takes "nan", "inf" and "1e400",
// and CLI::PositiveNumber passes NaN), and a main that never aborts.
#pragma once

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <iostream>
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

// Runs a tool's `run`: what a bug throws ends in a sentence and exit 1,
// never in an abort.
inline int RunGuarded(const char* tool, int (*run)(int, char**), int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << tool << ": failed inside " << tool << " (" << e.what() << "); please report it\n";
    return 1;
  }
}

}  // namespace pthead::tools
