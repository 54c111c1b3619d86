// The PTU's replies, parsed: pure functions, so that they can be tested and
// fuzzed apart from the serial line.
#pragma once

#include <optional>
#include <string>

#include "pthead/names.h"
#include "pthead/result.h"

namespace pthead::drivers {

// One reply line to `command` (without its CR LF): "* value" or "*" is the
// value (possibly empty); "! words" is an error in the unit's words (kLimit
// for a limit, kInvalidArgument otherwise); anything else is kParse.
Result<std::string> ParsePtuReply(const std::string& command, const std::string& line);

// The unit's position limit mode (manual 4.3.5; user limits on v3
// firmware): the factory limits found at reset (LE), a site's own (LU), or
// none (LD).
enum class LimitMode { kFactory, kUser, kDisabled };
// Their names in the simulated firmware's config (sim.firmware.limit_mode).
inline constexpr Named<LimitMode> kLimitModeNames[] = {{LimitMode::kFactory, "factory"},
                                                       {LimitMode::kUser, "user"},
                                                       {LimitMode::kDisabled, "disabled"}};

// L's answer, in either feedback mode: "DISABLED" and "user" (any case) are
// told apart from the factory limits' "ENABLED"; nullopt for anything else.
std::optional<LimitMode> ParseLimitMode(const std::string& value);

// An axis's power at rest (PH, TH; asr-ros/asr_flir_ptu_driver): regular,
// low, or off, where a stepper falls to a full-step detent.
enum class HoldPower { kRegular, kLow, kOff };
inline constexpr Named<HoldPower> kHoldPowerNames[] = {
    {HoldPower::kRegular, "regular"}, {HoldPower::kLow, "low"}, {HoldPower::kOff, "off"}};
// PH's or TH's answer by its word (REGULAR, LOW, OFF, any case); nullopt
// for anything else.
std::optional<HoldPower> ParseHoldPower(const std::string& value);

// Whether a mode query's answer says ENABLED (not DISABLED), in any case:
// PC's "Continuous pan is ENABLED", or the terse "ENABLED".
bool IsEnabled(const std::string& value);

// A query's value as a whole number; kParse otherwise.
Result<long> ParsePtuNumber(const std::string& command, const std::string& value);

// `s` without leading spaces and trailing spaces, CR and LF.
std::string TrimPtu(std::string s);

// The asynchronous limit events a unit runs into its other output: "!P"
// and "!T" tokens at the start of a line ("!P* 1234", "!T!T!P!P*", "!P"),
// each followed by another, by '*' or by the end. Returns the rest of the
// line and puts the axes that hit a limit ('P', 'T', in order) in *axes.
// "! Illegal Command" and the other errors are no events.
std::string TakeLimitEvents(const std::string& line, std::string* axes);

// Whether `line` is a unit powering up: its banner ("### ..." or
// "Initializing..."), which only a unit that lost its power prints.
bool IsPowerUpBanner(const std::string& line);

// Whether the text of a query's reply (after "* ") is a verbose one
// ("Current Pan position is 0"), which a unit told FT gives only after it
// lost its settings with its power.
bool IsVerboseAnswer(const std::string& value);

}  // namespace pthead::drivers
