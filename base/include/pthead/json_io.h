// JSON readers that name what is wrong by its JSON path, for every module
// that reads a config, a request or a file: members known or misspelt,
// numbers and integers in a range, a whole file parsed with the checks of
// json_text.h. The conventions' building blocks (transforms, intrinsics,
// charts) are read by pthead/calib/json_io.h, on top of these.
#pragma once

#include <cstdint>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>

#include "pthead/names.h"
#include "pthead/result.h"

namespace pthead::json_io {

// The JSON path of member `key` of `where` ("<where>.key") and of element
// `i` of `where` ("<where>[i]").
std::string MemberPath(std::string_view where, std::string_view key);
std::string ElementPath(std::string_view where, size_t i);

// Each reader takes `where`, the file and JSON path of `j` ("cfg.json: $.sim"),
// and fails with kParse: "<where>.<member>: expected ..., got ...".
Error Invalid(std::string_view where, std::string_view expected, const nlohmann::json& got);
// The first member of object `j` not in `known`, and the known name nearest
// to it (empty when none is near); nothing when all are known.
struct UnknownMember {
  std::string name, nearest;
};
std::optional<UnknownMember> FirstUnknownMember(const nlohmann::json& j,
                                                std::initializer_list<std::string_view> known);
// `names` joined by ", ".
std::string NameList(std::initializer_list<std::string_view> names);
// kParse for the first member of object `j` not in `known`, naming it, its
// path and the nearest known name: "<where>.tlt_deg: unknown member; did
// you mean tilt_deg?".
Status OnlyKnownMembers(const nlohmann::json& j, std::string_view where,
                        std::initializer_list<std::string_view> known);
// For the public file formats, whose readers take members they do not know
// (docs/files.md): kParse only for a member within two edits of a known
// one, which is a misspelling rather than a newer writer's addition:
// "<where>.til_steps: unknown member; did you mean tilt_steps?".
Status NoMisspeltMembers(const nlohmann::json& j, std::string_view where,
                         std::initializer_list<std::string_view> known);
// The name in `known` nearest to `name` (edit distance), or empty if none is near.
std::string Nearest(std::string_view name, std::initializer_list<std::string_view> known);

// A number as a person writes it: 1, 0.25, 1e+308 (not 1.0 or 1000000.0).
std::string NumberText(double v);
// A finite number within [lo, hi] at j, or kParse naming `where` and the range.
Result<double> NumberIn(const nlohmann::json& j, std::string_view where, double lo, double hi);

Result<double> Number(const nlohmann::json& j, std::string_view where);
Result<long> Integer(const nlohmann::json& j, std::string_view where);
Result<std::string> String(const nlohmann::json& j, std::string_view where);
// Optional member `key` of object `j`, range-checked, into *out when present
// (left as it is when absent): "<where>.<key>: expected a number from lo to hi".
Status OptionalNumber(const nlohmann::json& j, std::string_view key, std::string_view where,
                      double lo, double hi, double* out);
Status OptionalInteger(const nlohmann::json& j, std::string_view key, std::string_view where,
                       long lo, long hi, int* out);
// Optional member `key` of object `j`, true or false, into *out when present.
Status OptionalBool(const nlohmann::json& j, std::string_view key, std::string_view where,
                    bool* out);
// Optional member `key` of object `j`, one of `table`'s names, into *out
// when present: "<where>.<key>: expected "a", "b" or "c", got ...".
template <typename E, size_t N>
Status OptionalNamed(const nlohmann::json& j, std::string_view key, std::string_view where,
                     const Named<E> (&table)[N], E* out) {
  if (!j.is_object() || !j.contains(std::string(key))) return {};
  const nlohmann::json& m = j[std::string(key)];
  auto value = m.is_string() ? ValueNamed(table, m.get<std::string>()) : std::nullopt;
  if (!value) return Invalid(MemberPath(where, key), NamesOf(table, NameList::kQuotedOr), m);
  *out = *value;
  return {};
}

// The member `key` of object `j`; kParse naming it when absent.
Result<const nlohmann::json*> Member(const nlohmann::json& j, std::string_view key,
                                     std::string_view where);
// Parses text as one JSON value, failing with kParse naming `file` and the
// position; a NUL byte or a member named twice in one object fails too.
Result<nlohmann::json> ParseText(const std::string& text, std::string_view file);

// The largest JSON file read: a config, a session of hundreds of views.
inline constexpr std::uint64_t kMaxJsonFileBytes = 64ull << 20;

// Reads and parses a regular file of at most `max_bytes` (kNotFound, kIo,
// kInvalidArgument or kParse, each naming it).
Result<nlohmann::json> ReadFile(const std::string& file,
                                std::uint64_t max_bytes = kMaxJsonFileBytes);

}  // namespace pthead::json_io
