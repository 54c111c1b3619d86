// What nlohmann::json lets through and a JSON text must not hold: a NUL
// byte (its lexer takes one for the end of the input, so `{...}\0garbage`
// parses as `{...}`) and an object that names a member twice (the last one
// silently wins). The daemon's requests and every file pthead reads are
// checked with these.
#pragma once

#include <optional>
#include <string>
#include <string_view>

namespace pthead {

// The offset of the first NUL byte in `text`, if any. No JSON text holds
// one: inside a string it must be written \u0000.
std::optional<size_t> NulByte(std::string_view text);

// The path of the first member an object of `text` names twice, in the
// config's notation ($.params.pan_deg, $.views[2].pan_steps), or nullopt.
// `text` must be valid JSON (parse it first).
std::optional<std::string> DuplicateMember(std::string_view text);

}  // namespace pthead
