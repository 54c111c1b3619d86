// One table of names per enum, and the three things every enum at a JSON
// or command-line edge needs from it: a value's name, the value a name
// stands for, and the list of names for a message. A table lists every
// value once, in the order messages list them:
//
//   inline constexpr Named<Method> kMethodNames[] = {
//       {Method::kLm, "lm"}, {Method::kEa, "ea"}, {Method::kClosedForm, "closed-form"}};
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace pthead {

template <typename E>
struct Named {
  E value;
  std::string_view name;
};

// The name of `value`: every value is in its table, so the fallback (the
// first name) is never reached by a value the enum has.
template <typename E, size_t N>
constexpr std::string_view NameOf(const Named<E> (&table)[N], E value) {
  for (const Named<E>& entry : table) {
    if (entry.value == value) return entry.name;
  }
  return table[0].name;
}

// The value `name` stands for, or nullopt.
template <typename E, size_t N>
constexpr std::optional<E> ValueNamed(const Named<E> (&table)[N], std::string_view name) {
  for (const Named<E>& entry : table) {
    if (entry.name == name) return entry.value;
  }
  return std::nullopt;
}

// The names for a message: `a, b, c`, or quoted, `"a", "b" or "c"`.
enum class NameList { kCommas, kQuotedOr };
template <typename E, size_t N>
std::string NamesOf(const Named<E> (&table)[N], NameList style = NameList::kCommas) {
  std::string out;
  for (size_t i = 0; i < N; ++i) {
    if (style == NameList::kCommas) {
      out += (i == 0 ? "" : ", ") + std::string(table[i].name);
    } else {
      out += (i == 0       ? ""
              : i + 1 == N ? " or "
                           : ", ") +
             ("\"" + std::string(table[i].name) + "\"");
    }
  }
  return out;
}

}  // namespace pthead
