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
#include <optional>
#include <sstream>
#include <string>

namespace pthead::tools {

// Whether `text` is written as a decimal number (digits, a sign, a point,
// an exponent): strtod and CLI11 also take 0x10, inf and nan.
inline bool IsDecimal(const std::string& text) {
  bool digit = false;
  for (char c : text) {
    if (c >= '0' && c <= '9') {
      digit = true;
    } else if (c != '+' && c != '-' && c != '.' && c != 'e' && c != 'E') {
      return false;
    }
  }
  return digit;
}

// The number `text` is, when it is a finite decimal one.
inline std::optional<double> FiniteNumber(const std::string& text) {
  if (!IsDecimal(text)) return std::nullopt;
  errno = 0;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end == text.c_str() || *end != '\0' || errno == ERANGE || !std::isfinite(v)) {
    return std::nullopt;
  }
  return v;
}

// A finite decimal number.
inline const CLI::Validator kFinite(
    [](std::string& text) -> std::string {
      return FiniteNumber(text) ? "" : "not a finite decimal number: " + text;
    },
    "FINITE");

// A finite number above 0.
inline const CLI::Validator kPositive(
    [](std::string& text) -> std::string {
      const auto v = FiniteNumber(text);
      return v && *v > 0 ? "" : "must be a number above 0, got " + text;
    },
    "POSITIVE");

// A finite number from lo to hi.
inline CLI::Validator Within(double lo, double hi) {
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        const auto v = FiniteNumber(text);
        if (v && *v >= lo && *v <= hi) return "";
        std::ostringstream why;
        why << "must be a number from " << lo << " to " << hi << ", got " << text;
        return why.str();
      },
      "NUMBER");
}

// A whole decimal number that fits a long (CLI11 takes 0x10 as 16, and
// clamps 99999999999999999999).
inline const CLI::Validator kInteger(
    [](std::string& text) -> std::string {
      const bool decimal =
          !text.empty() && text.find_first_not_of("+-0123456789") == std::string::npos;
      errno = 0;
      char* end = nullptr;
      (void)std::strtol(text.c_str(), &end, 10);
      if (!decimal || end == text.c_str() || *end != '\0' || errno == ERANGE) {
        return "not a whole number in range: " + text;
      }
      return "";
    },
    "INTEGER");

// A text that is not empty (an empty --output would be dropped unseen).
inline const CLI::Validator kNonEmpty(
    [](std::string& text) -> std::string { return text.empty() ? "must not be empty" : ""; },
    "TEXT");

// After a parse of `app` with extras allowed at every level that has
// commands: the usage error for a level given no command or an unknown
// one, naming its commands ("unknown command \"nosuch\" after calibration;
// its commands are show, export"); "" when the command line names a whole
// command.
inline std::string CommandProblem(const CLI::App& app) {
  const CLI::App* at = &app;
  std::string path;
  for (;;) {
    const auto all = at->get_subcommands({});
    if (all.empty()) return "";
    std::string names;
    for (const CLI::App* sub : all) names += (names.empty() ? "" : ", ") + sub->get_name();
    const std::string after = path.empty() ? "" : " after " + path;
    const std::string listed =
        (path.empty() ? "; the commands are " : "; its commands are ") + names + " (see --help)";
    const auto chosen = at->get_subcommands();
    if (chosen.empty()) {
      if (at->remaining().empty()) return "a command is needed" + after + listed;
      return "unknown command \"" + at->remaining().front() + "\"" + after + listed;
    }
    if (!at->remaining().empty()) {
      return "unexpected \"" + at->remaining().front() + "\" after " +
             (path.empty() ? "" : path + " ") + chosen.front()->get_name() + " (see --help)";
    }
    at = chosen.front();
    path += (path.empty() ? "" : " ") + at->get_name();
  }
}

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
