// JSON-RPC 2.0 messages, one JSON object per line (docs/protocol.md).
//
// Parsing never throws: a line that is not a valid request yields the error
// reply the spec asks for (-32700 parse error, -32600 invalid request).
#pragma once

#include <cstddef>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <variant>

#include "pthead/result.h"

namespace pthead::protocol {

// JSON-RPC's own codes, and ours in -32000..-32099.
enum RpcCode : int {
  kParseError = -32700,
  kInvalidRequest = -32600,
  kMethodNotFound = -32601,
  kInvalidParams = -32602,
  kInternalError = -32603,
  kBusy = -32000,
  kLimitExceeded = -32001,
  kHardwareTimeout = -32002,
  kDeviceGone = -32003,
  kCameraError = -32004,
  kChartNotFound = -32005,
  kCalibrationFailed = -32006,
  kNotFound = -32007,
  kCancelled = -32008,
  kForbidden = -32009,
  kStorageError = -32010,
  kMotorFault = -32011,
};

// The longest line a peer may send, and the deepest nesting it may use.
inline constexpr std::size_t kMaxLineBytes = 1 << 20;
inline constexpr int kMaxDepth = 64;

struct RpcError {
  int code = kInternalError;
  std::string message;
  nlohmann::json data;  // null when there is nothing more to say
};

// A request's id, echoed in the reply exactly as the peer wrote it: a
// number is kept as its text too (18446744073709551616 or 1.50 would not
// survive a round trip through a double).
class RequestId {
 public:
  RequestId() = default;           // null
  RequestId(std::nullptr_t) {}     // NOLINT: null
  RequestId(nlohmann::json value)  // NOLINT: a string, an integer or null, as written
      : value_(std::move(value)), text_(value_.dump()) {}
  RequestId(nlohmann::json value, std::string text)
      : value_(std::move(value)), text_(std::move(text)) {}
  [[nodiscard]] const nlohmann::json& value() const { return value_; }
  [[nodiscard]] const std::string& text() const { return text_; }  // JSON text

 private:
  nlohmann::json value_;
  std::string text_ = "null";
};

struct Request {
  RequestId id;  // null for a notification
  bool notification = false;
  std::string method;
  nlohmann::json params = nlohmann::json::object();  // always an object
};

// A request, or the error reply to send (with the request's id if known).
struct Rejection {
  RequestId id;
  RpcError error;
};
std::variant<Request, Rejection> ParseRequest(std::string_view line);

// The reply lines (no trailing newline).
std::string ResultLine(const RequestId& id, const nlohmann::json& result);
std::string ErrorLine(const RequestId& id, const RpcError& error);
std::string NotificationLine(std::string_view method, const nlohmann::json& params);
std::string RequestLine(const nlohmann::json& id, std::string_view method,
                        const nlohmann::json& params);

// A reply as a client reads it: the result, or the error.
struct Response {
  nlohmann::json id;
  std::optional<nlohmann::json> result;
  std::optional<RpcError> error;
  // A notification (method "event") instead of a reply.
  std::optional<nlohmann::json> event;
};
Result<Response> ParseResponse(std::string_view line);

// The JSON-RPC code for one of pthead's error codes.
int RpcCodeFor(ErrorCode code);

}  // namespace pthead::protocol
