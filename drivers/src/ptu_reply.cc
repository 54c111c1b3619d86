#include "pthead/drivers/ptu_reply.h"

#include <cctype>
#include <charconv>

namespace pthead::drivers {

std::string TrimPtu(std::string s) {
  while (!s.empty() && (s.back() == '\r' || s.back() == '\n' || s.back() == ' ')) s.pop_back();
  size_t start = 0;
  while (start < s.size() && s[start] == ' ') ++start;
  return s.substr(start);
}

std::string TakeLimitEvents(const std::string& line, std::string* axes) {
  size_t at = 0;
  while (at + 1 < line.size() && line[at] == '!' && (line[at + 1] == 'P' || line[at + 1] == 'T') &&
         (at + 2 == line.size() || line[at + 2] == '!' || line[at + 2] == '*')) {
    if (axes != nullptr) *axes += line[at + 1];
    at += 2;
  }
  return line.substr(at);
}

namespace {

std::string Lower(const std::string& s) {
  std::string lower;
  for (char c : s) lower += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return lower;
}

}  // namespace

bool IsEnabled(const std::string& value) {
  const std::string lower = Lower(value);
  return lower.find("enabled") != std::string::npos && lower.find("disabled") == std::string::npos;
}

std::optional<HoldPower> ParseHoldPower(const std::string& value) {
  const std::string lower = Lower(value);
  if (lower.find("regular") != std::string::npos) return HoldPower::kRegular;
  if (lower.find("low") != std::string::npos) return HoldPower::kLow;
  if (lower.find("off") != std::string::npos) return HoldPower::kOff;
  return std::nullopt;
}

std::optional<LimitMode> ParseLimitMode(const std::string& value) {
  const std::string lower = Lower(value);
  if (lower.find("disabled") != std::string::npos) return LimitMode::kDisabled;
  if (lower.find("user") != std::string::npos) return LimitMode::kUser;
  if (lower.find("enabled") != std::string::npos) return LimitMode::kFactory;
  return std::nullopt;
}

bool IsPowerUpBanner(const std::string& line) {
  return line.rfind("###", 0) == 0 || line.find("Initializing") != std::string::npos;
}

bool IsVerboseAnswer(const std::string& value) {
  return !value.empty() && std::isalpha(static_cast<unsigned char>(value.front())) &&
         value.find(" is ") != std::string::npos;
}

Result<std::string> ParsePtuReply(const std::string& command, const std::string& line) {
  if (line.rfind('*', 0) == 0) return TrimPtu(line.substr(1));
  if (line.rfind('!', 0) == 0) {
    const std::string words = TrimPtu(line.substr(1));
    const bool limit = words.find("allowable") != std::string::npos;
    return MakeError(limit ? ErrorCode::kLimit : ErrorCode::kInvalidArgument,
                     "the PTU refused " + command + ": " + words);
  }
  return MakeError(ErrorCode::kParse,
                   "the PTU answered '" + line + "' to " + command + ": not a PTU reply");
}

Result<long> ParsePtuNumber(const std::string& command, const std::string& value) {
  long v = 0;
  const char* end = value.data() + value.size();
  const auto [ptr, ec] = std::from_chars(value.data(), end, v);
  if (!value.empty() && ec == std::errc() && ptr == end) return v;
  return MakeError(ErrorCode::kParse,
                   "the PTU answered '" + value + "' to " + command + ": expected a number");
}

}  // namespace pthead::drivers
