#include "pthead/json_io.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdio>
#include <vector>

#include "pthead/files.h"
#include "pthead/json_text.h"

namespace pthead::json_io {

std::string MemberPath(std::string_view where, std::string_view key) {
  return std::string(where) + "." + std::string(key);
}

std::string ElementPath(std::string_view where, size_t i) {
  return std::string(where) + "[" + std::to_string(i) + "]";
}

namespace {

std::string Describe(const nlohmann::json& j) {
  switch (j.type()) {
    case nlohmann::json::value_t::null:
      return "null";
    case nlohmann::json::value_t::boolean:
      return "a boolean";
    case nlohmann::json::value_t::string:
      return "a string";
    case nlohmann::json::value_t::array:
      return "an array of " + std::to_string(j.size());
    case nlohmann::json::value_t::object:
      return "an object";
    case nlohmann::json::value_t::discarded:
      return "nothing";
    default: {
      std::string s = j.dump();
      return s.size() > 24 ? s.substr(0, 24) + "..." : s;
    }
  }
}

}  // namespace

Error Invalid(std::string_view where, std::string_view expected, const nlohmann::json& got) {
  return MakeError(ErrorCode::kParse, std::string(where) + ": expected " + std::string(expected) +
                                          ", got " + Describe(got));
}

namespace {

// Levenshtein distance, one row at a time.
size_t EditDistance(std::string_view a, std::string_view b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diagonal = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diagonal = up;
    }
  }
  return row[b.size()];
}

}  // namespace

std::string Nearest(std::string_view name, std::initializer_list<std::string_view> known) {
  std::string best;
  size_t best_distance = std::max<size_t>(2, name.size() / 3) + 1;  // near: a third of it, or 2
  for (std::string_view k : known) {
    const size_t d = EditDistance(name, k);
    const bool prefix =
        k.size() > name.size() ? k.substr(0, name.size()) == name : name.substr(0, k.size()) == k;
    if (d < best_distance || (prefix && best.empty())) {
      best = std::string(k);
      best_distance = d;
    }
  }
  return best;
}

std::optional<UnknownMember> FirstUnknownMember(const nlohmann::json& j,
                                                std::initializer_list<std::string_view> known) {
  if (!j.is_object()) return std::nullopt;
  for (const auto& [key, value] : j.items()) {
    if (std::find(known.begin(), known.end(), key) == known.end()) {
      return UnknownMember{key, Nearest(key, known)};
    }
  }
  return std::nullopt;
}

std::string NameList(std::initializer_list<std::string_view> names) {
  std::string list;
  for (std::string_view k : names) list += (list.empty() ? "" : ", ") + std::string(k);
  return list;
}

Status OnlyKnownMembers(const nlohmann::json& j, std::string_view where,
                        std::initializer_list<std::string_view> known) {
  const std::optional<UnknownMember> unknown = FirstUnknownMember(j, known);
  if (!unknown) return {};
  return MakeError(
      ErrorCode::kParse,
      std::string(where) + "." + unknown->name + ": unknown member" +
          (unknown->nearest.empty() ? "" : "; did you mean " + unknown->nearest + "?") +
          " (known: " + NameList(known) + ")");
}

Status NoMisspeltMembers(const nlohmann::json& j, std::string_view where,
                         std::initializer_list<std::string_view> known) {
  if (!j.is_object()) return {};
  for (const auto& [key, value] : j.items()) {
    if (std::find(known.begin(), known.end(), key) != known.end()) continue;
    for (std::string_view k : known) {
      if (key.size() > 3 && EditDistance(key, k) <= 2) {
        return MakeError(ErrorCode::kParse, std::string(where) + "." + key +
                                                ": unknown member; did you mean " + std::string(k) +
                                                "?");
      }
    }
  }
  return {};
}

Result<double> Number(const nlohmann::json& j, std::string_view where) {
  if (!j.is_number()) return Invalid(where, "a number", j);
  const double v = j.get<double>();
  if (!std::isfinite(v)) return Invalid(where, "a finite number", j);
  return v;
}

Result<long> Integer(const nlohmann::json& j, std::string_view where) {
  if (j.is_number_integer()) {
    if (j.is_number_unsigned() && j.get<unsigned long>() > static_cast<unsigned long>(LONG_MAX)) {
      return Invalid(where, "an integer in range", j);
    }
    return j.get<long>();
  }
  return Invalid(where, "an integer", j);
}

Result<std::string> String(const nlohmann::json& j, std::string_view where) {
  if (!j.is_string()) return Invalid(where, "a string", j);
  return j.get<std::string>();
}

std::string NumberText(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.15g", v);
  return text;
}

Result<double> NumberIn(const nlohmann::json& j, std::string_view where, double lo, double hi) {
  auto v = Number(j, where);
  if (!v) return v.error();
  if (*v < lo || *v > hi) {
    return Invalid(where, "a number from " + NumberText(lo) + " to " + NumberText(hi), j);
  }
  return v;
}

Status OptionalNumber(const nlohmann::json& j, std::string_view key, std::string_view where,
                      double lo, double hi, double* out) {
  if (!j.is_object() || !j.contains(std::string(key))) return {};
  auto v = NumberIn(j[std::string(key)], MemberPath(where, key), lo, hi);
  if (!v) return v.error();
  *out = *v;
  return {};
}

Status OptionalInteger(const nlohmann::json& j, std::string_view key, std::string_view where,
                       long lo, long hi, int* out) {
  if (!j.is_object() || !j.contains(std::string(key))) return {};
  const nlohmann::json& m = j[std::string(key)];
  auto v = Integer(m, MemberPath(where, key));
  if (!v) return v.error();
  if (*v < lo || *v > hi) {
    return Invalid(MemberPath(where, key),
                   "an integer from " + std::to_string(lo) + " to " + std::to_string(hi), m);
  }
  *out = static_cast<int>(*v);
  return {};
}

Status OptionalBool(const nlohmann::json& j, std::string_view key, std::string_view where,
                    bool* out) {
  if (!j.is_object() || !j.contains(std::string(key))) return {};
  const nlohmann::json& m = j[std::string(key)];
  if (!m.is_boolean()) return Invalid(MemberPath(where, key), "true or false", m);
  *out = m.get<bool>();
  return {};
}

Result<const nlohmann::json*> Member(const nlohmann::json& j, std::string_view key,
                                     std::string_view where) {
  if (!j.is_object()) return Invalid(where, "an object", j);
  auto it = j.find(std::string(key));
  if (it == j.end()) {
    return MakeError(ErrorCode::kParse, MemberPath(where, key) + ": missing (required)");
  }
  return &*it;
}

Result<nlohmann::json> ParseText(const std::string& text, std::string_view file) {
  if (auto at = NulByte(text)) {
    return MakeError(ErrorCode::kParse, std::string(file) +
                                            ": not valid JSON (a NUL byte at byte " +
                                            std::to_string(*at + 1) + ")");
  }
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {  // parse_error, and out_of_range for 1e400
    return MakeError(ErrorCode::kParse,
                     std::string(file) + ": not valid JSON (" +
                         std::string(e.what()).substr(std::string(e.what()).find(' ') + 1) + ")");
  }
  // Which of two values was meant cannot be told: neither is taken.
  if (auto twice = DuplicateMember(text)) {
    return MakeError(ErrorCode::kParse,
                     std::string(file) + ": " + *twice + " appears twice; keep one of them");
  }
  return doc;
}

Result<nlohmann::json> ReadFile(const std::string& file, std::uint64_t max_bytes) {
  auto text = ReadRegularFile(file, max_bytes);
  if (!text) return text.error();
  return ParseText(*text, file);
}

}  // namespace pthead::json_io
