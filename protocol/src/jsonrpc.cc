#include "pthead/protocol/jsonrpc.h"

#include "pthead/json_text.h"

namespace pthead::protocol {
namespace {

using nlohmann::json;

// Nesting depth of a JSON text, outside strings; stops counting past the
// limit. Checked before parsing so that a hostile line cannot recurse deep.
int Depth(std::string_view text) {
  int depth = 0, deepest = 0;
  bool in_string = false, escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      deepest = std::max(deepest, ++depth);
      if (deepest > kMaxDepth) return deepest;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return deepest;
}

bool ValidId(const json& id) { return id.is_null() || id.is_string() || id.is_number(); }

// The text of the top-level member "id" when it is a number, as written:
// a SAX pass over the (already parsed, so valid) line, which hands each
// number over with its own text.
class IdText : public json::json_sax_t {
 public:
  std::string text;
  bool null() override { return Value(); }
  bool boolean(bool) override { return Value(); }
  // Integers within 64 bits come back exactly; beyond, and fractions, are floats.
  bool number_integer(number_integer_t) override { return Value(); }
  bool number_unsigned(number_unsigned_t) override { return Value(); }
  bool number_float(number_float_t, const string_t& s) override { return Number(s); }
  bool string(string_t&) override { return Value(); }
  bool binary(binary_t&) override { return Value(); }
  bool start_object(std::size_t) override { return Open(); }
  bool end_object() override { return Close(); }
  bool start_array(std::size_t) override { return Open(); }
  bool end_array() override { return Close(); }
  bool key(string_t& k) override {
    id_next_ = depth_ == 1 && k == "id";
    return true;
  }
  bool parse_error(std::size_t, const std::string&, const json::exception&) override {
    return false;
  }

 private:
  bool Number(const string_t& s) {
    if (id_next_) text = s;
    return Value();
  }
  bool Value() {
    id_next_ = false;
    return true;
  }
  bool Open() {
    ++depth_;
    return Value();
  }
  bool Close() {
    --depth_;
    return true;
  }
  int depth_ = 0;
  bool id_next_ = false;
};

// The request's id with the text to echo.
RequestId IdOf(const json& id, std::string_view line) {
  if (!id.is_number()) return RequestId(id);
  IdText sax;
  (void)json::sax_parse(line, &sax);
  return sax.text.empty() ? RequestId(id) : RequestId(id, sax.text);
}

std::string Dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

// The line parsed as one JSON value, or why not: too long, too deep, a NUL
// byte (which nlohmann takes for the end), or not JSON at all.
std::variant<json, Rejection> ParseLine(std::string_view line) {
  if (line.size() > kMaxLineBytes) {
    return Rejection{nullptr, {kInvalidRequest, "the request is longer than 1 MiB", nullptr}};
  }
  if (Depth(line) > kMaxDepth) {
    return Rejection{nullptr,
                     {kInvalidRequest, "the request nests deeper than 64 levels", nullptr}};
  }
  if (auto at = NulByte(line)) {
    return Rejection{nullptr,
                     {kParseError,
                      "parse error: the line holds a NUL byte at byte " + std::to_string(*at + 1) +
                          " (JSON writes one as \\u0000 inside a string)",
                      nullptr}};
  }
  try {
    return json::parse(line);
  } catch (const json::exception& e) {  // parse_error, and out_of_range for 1e400
    // nlohmann's own words name the byte and what was expected there.
    std::string why = e.what();
    if (const size_t at = why.find("] "); at != std::string::npos) why = why.substr(at + 2);
    return Rejection{
        nullptr, {kParseError, "parse error: the line is not valid JSON (UTF-8): " + why, nullptr}};
  }
}

}  // namespace

std::variant<Request, Rejection> ParseRequest(std::string_view line) {
  auto parsed = ParseLine(line);
  if (auto* rejection = std::get_if<Rejection>(&parsed)) return std::move(*rejection);
  const json doc = std::get<json>(std::move(parsed));
  if (doc.is_array()) {
    return Rejection{
        nullptr,
        {kInvalidRequest, "batches are not supported: send one request per line", nullptr}};
  }
  if (!doc.is_object()) {
    return Rejection{nullptr, {kInvalidRequest, "a request must be a JSON object", nullptr}};
  }
  RequestId id;
  const bool has_id = doc.contains("id");
  if (has_id) {
    id = IdOf(doc["id"], line);
    if (!ValidId(id.value())) {
      return Rejection{nullptr,
                       {kInvalidRequest, "\"id\" must be a string, a number or null", nullptr}};
    }
  }
  // Which of two values was meant cannot be told: the request is refused.
  if (auto twice = DuplicateMember(line)) {
    const bool in_params = twice->rfind("$.params.", 0) == 0;
    return Rejection{*twice == "$.id" ? RequestId() : id,
                     {in_params ? kInvalidParams : kInvalidRequest,
                      "the member " + *twice + " appears twice; send it once", nullptr}};
  }
  if (!doc.contains("jsonrpc") || doc["jsonrpc"] != "2.0") {
    return Rejection{id, {kInvalidRequest, "\"jsonrpc\" must be \"2.0\"", nullptr}};
  }
  if (!doc.contains("method") || !doc["method"].is_string()) {
    return Rejection{id, {kInvalidRequest, "\"method\" must be a string", nullptr}};
  }
  Request r;
  r.id = id;
  r.notification = !has_id;
  r.method = doc["method"].get<std::string>();
  if (doc.contains("params")) {
    if (!doc["params"].is_object()) {
      return Rejection{id,
                       {kInvalidParams, "\"params\" must be an object of named members", nullptr}};
    }
    r.params = doc["params"];
  }
  return r;
}

// Written out rather than dumped whole, so that the id goes back as its text.
std::string ResultLine(const RequestId& id, const json& result) {
  return R"({"jsonrpc":"2.0","id":)" + id.text() + R"(,"result":)" + Dump(result) + "}";
}

std::string ErrorLine(const RequestId& id, const RpcError& error) {
  json e = {{"code", error.code}, {"message", error.message}};
  if (!error.data.is_null()) e["data"] = error.data;
  return R"({"jsonrpc":"2.0","id":)" + id.text() + R"(,"error":)" + Dump(e) + "}";
}

std::string NotificationLine(std::string_view method, const json& params) {
  return json{{"jsonrpc", "2.0"}, {"method", method}, {"params", params}}.dump(
      -1, ' ', false, json::error_handler_t::replace);
}

std::string RequestLine(const json& id, std::string_view method, const json& params) {
  return json{{"jsonrpc", "2.0"}, {"id", id}, {"method", method}, {"params", params}}.dump(
      -1, ' ', false, json::error_handler_t::replace);
}

Result<Response> ParseResponse(std::string_view line) {
  if (Depth(line) > kMaxDepth) {
    return MakeError(ErrorCode::kParse, "the daemon's reply nests too deep");
  }
  // parse() without exceptions still throws out_of_range on 1e400; and
  // value() throws when a member has another type than its default.
  json doc;
  try {
    doc = json::parse(line, nullptr, false);
  } catch (const json::exception&) {
    doc = json::value_t::discarded;
  }
  if (doc.is_discarded() || !doc.is_object() || !doc.contains("jsonrpc") ||
      doc["jsonrpc"] != "2.0") {
    return MakeError(ErrorCode::kParse, "the daemon's reply is not a JSON-RPC 2.0 message");
  }
  Response r;
  if (doc.contains("method")) {
    r.event = doc.contains("params") ? doc["params"] : json::object();
    return r;
  }
  r.id = doc.contains("id") ? doc["id"] : json();
  if (doc.contains("result")) {
    r.result = doc["result"];
  } else if (doc.contains("error") && doc["error"].is_object()) {
    const json& e = doc["error"];
    RpcError err;
    err.code = e.contains("code") && e["code"].is_number_integer()
                   ? e["code"].get<int>()
                   : static_cast<int>(kInternalError);
    err.message = e.contains("message") && e["message"].is_string()
                      ? e["message"].get<std::string>()
                      : std::string();
    err.data = e.contains("data") ? e["data"] : json();
    r.error = err;
  } else {
    return MakeError(ErrorCode::kParse, "the daemon's reply has neither a result nor an error");
  }
  return r;
}

int RpcCodeFor(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
      return kInvalidParams;
    case ErrorCode::kNotFound:
      return kNotFound;
    case ErrorCode::kIo:
      return kStorageError;
    case ErrorCode::kParse:
      return kInvalidParams;
    case ErrorCode::kTimeout:
      return kHardwareTimeout;
    case ErrorCode::kDeviceGone:
      return kDeviceGone;
    case ErrorCode::kBusy:
      return kBusy;
    case ErrorCode::kLimit:
      return kLimitExceeded;
    case ErrorCode::kCamera:
      return kCameraError;
    case ErrorCode::kChartNotFound:
      return kChartNotFound;
    case ErrorCode::kDegenerate:
      return kCalibrationFailed;
    case ErrorCode::kNoConvergence:
      return kCalibrationFailed;
    case ErrorCode::kCancelled:
      return kCancelled;
    case ErrorCode::kMotorFault:
      return kMotorFault;
    case ErrorCode::kInternal:
      return kInternalError;
  }
  return kInternalError;
}

}  // namespace pthead::protocol
