// The PTU's replies, parsed: pure functions, so that they can be tested and
// fuzzed apart from the serial line.
#pragma once

#include <string>

#include "pthead/result.h"

namespace pthead::drivers {

// One reply line to `command` (without its CR LF): "* value" or "*" is the
// value (possibly empty); "! words" is an error in the unit's words (kLimit
// for a limit, kInvalidArgument otherwise); anything else is kParse.
Result<std::string> ParsePtuReply(const std::string& command, const std::string& line);

// A query's value as a whole number; kParse otherwise.
Result<long> ParsePtuNumber(const std::string& command, const std::string& value);

// `s` without leading spaces and trailing spaces, CR and LF.
std::string TrimPtu(std::string s);

}  // namespace pthead::drivers
