#include "pthead/protocol/jsonrpc.h"

#include <gtest/gtest.h>

namespace pthead::protocol {
namespace {

using nlohmann::json;

Rejection Rejected(std::string_view line) {
  auto r = ParseRequest(line);
  EXPECT_TRUE(std::holds_alternative<Rejection>(r)) << line;
  return std::holds_alternative<Rejection>(r) ? std::get<Rejection>(r) : Rejection{};
}

TEST(JsonRpc, IdsAreEchoedExactlyAsSent) {
  for (const std::string id : {"18446744073709551616", "1.50", "1e2", "7", "-9223372036854775808",
                               "18446744073709551615", R"("abc")", "null"}) {
    auto r = ParseRequest(R"({"jsonrpc":"2.0","id":)" + id + R"(,"method":"status"})");
    ASSERT_TRUE(std::holds_alternative<Request>(r)) << id;
    const RequestId& echoed = std::get<Request>(r).id;
    const std::string reply = ResultLine(echoed, json{{"ok", true}});
    EXPECT_EQ(reply, R"({"jsonrpc":"2.0","id":)" + id + R"(,"result":{"ok":true}})");
    EXPECT_EQ(ErrorLine(echoed, {kBusy, "busy", nullptr}),
              R"({"jsonrpc":"2.0","id":)" + id + R"(,"error":{"code":-32000,"message":"busy"}})");
  }
  // A rejected request keeps its id exactly too.
  auto bad = ParseRequest(R"({"jsonrpc":"1.0","id":1.50,"method":"status"})");
  ASSERT_TRUE(std::holds_alternative<Rejection>(bad));
  EXPECT_EQ(std::get<Rejection>(bad).id.text(), "1.50");
}

TEST(JsonRpc, ParsesARequestWithNamedParams) {
  auto r = ParseRequest(R"({"jsonrpc":"2.0","id":7,"method":"move","params":{"pan_deg":5}})");
  ASSERT_TRUE(std::holds_alternative<Request>(r));
  const Request& q = std::get<Request>(r);
  EXPECT_EQ(q.id.value(), 7);
  EXPECT_FALSE(q.notification);
  EXPECT_EQ(q.method, "move");
  EXPECT_EQ(q.params["pan_deg"], 5);
  auto n = ParseRequest(R"({"jsonrpc":"2.0","method":"stop"})");
  ASSERT_TRUE(std::holds_alternative<Request>(n));
  EXPECT_TRUE(std::get<Request>(n).notification);
  EXPECT_TRUE(std::get<Request>(n).params.is_object());
}

// nlohmann takes the last of two members and stops at a NUL byte; a
// request is refused for either, naming the member or the byte.
TEST(JsonRpc, RejectsAMemberGivenTwiceAndBytesAfterANul) {
  const Rejection twice =
      Rejected(R"({"jsonrpc":"2.0","id":4,"method":"move","params":{"pan_deg":1,"pan_deg":2}})");
  EXPECT_EQ(twice.error.code, kInvalidParams);
  EXPECT_EQ(twice.error.message, "the member $.params.pan_deg appears twice; send it once");
  EXPECT_EQ(twice.id.text(), "4");
  const Rejection method = Rejected(R"({"jsonrpc":"2.0","id":5,"method":"stop","method":"move"})");
  EXPECT_EQ(method.error.code, kInvalidRequest);
  EXPECT_NE(method.error.message.find("$.method appears twice"), std::string::npos);
  EXPECT_TRUE(Rejected(R"({"jsonrpc":"2.0","id":1,"id":2,"method":"stop"})").id.value().is_null());
  using namespace std::string_literals;
  const Rejection nul = Rejected("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"stop\"}\0garbage"s);
  EXPECT_EQ(nul.error.code, kParseError);
  EXPECT_NE(nul.error.message.find("a NUL byte at byte 41"), std::string::npos)
      << nul.error.message;
  // The same name in two objects is fine.
  EXPECT_TRUE(std::holds_alternative<Request>(
      ParseRequest(R"({"jsonrpc":"2.0","id":1,"method":"m","params":{"a":{"x":1},"b":{"x":2}}})")));
}

TEST(JsonRpc, RejectsBadInputWithTheRightCodes) {
  EXPECT_EQ(Rejected("{\"jsonrpc\":").error.code, kParseError);
  EXPECT_EQ(Rejected("\xff\xfe").error.code, kParseError);
  EXPECT_EQ(Rejected("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"a\xc3\"}").error.code,
            kParseError);
  EXPECT_EQ(Rejected("[]").error.code, kInvalidRequest);
  EXPECT_EQ(Rejected(R"([{"jsonrpc":"2.0","id":1,"method":"status"}])").error.code,
            kInvalidRequest);
  EXPECT_EQ(Rejected("42").error.code, kInvalidRequest);
  EXPECT_EQ(Rejected(R"({"id":1,"method":"status"})").error.code, kInvalidRequest);
  // A number beyond a double: nlohmann throws out_of_range, not parse_error.
  const Rejection overflow =
      Rejected(R"({"jsonrpc":"2.0","id":1,"method":"m","params":{"x":1e400}})");
  EXPECT_EQ(overflow.error.code, kParseError);
  EXPECT_NE(overflow.error.message.find("number overflow"), std::string::npos)
      << overflow.error.message;
  EXPECT_EQ(Rejected("").error.code, kParseError);
  EXPECT_EQ(Rejected("NaN").error.code, kParseError);
}

TEST(JsonRpc, KeepsTheIdOfAnInvalidRequest) {
  const Rejection r = Rejected(R"({"jsonrpc":"2.0","id":"abc","method":5})");
  EXPECT_EQ(r.id.value(), "abc");
  EXPECT_EQ(r.error.code, kInvalidRequest);
  const Rejection p = Rejected(R"({"jsonrpc":"2.0","id":3,"method":"move","params":[1,2]})");
  EXPECT_EQ(p.id.value(), 3);
  EXPECT_EQ(p.error.code, kInvalidParams);
  EXPECT_EQ(Rejected(R"({"jsonrpc":"2.0","id":{"x":1},"method":"status"})").id.value(), nullptr);
}

TEST(JsonRpc, BoundsDepthAndLength) {
  const std::string deep = std::string(100000, '[') + std::string(100000, ']');
  EXPECT_EQ(Rejected(deep).error.code, kInvalidRequest);
  // Brackets inside strings do not count.
  const std::string quoted =
      R"({"jsonrpc":"2.0","id":1,"method":")" + std::string(200, '[') + "\"}";
  EXPECT_TRUE(std::holds_alternative<Request>(ParseRequest(quoted)));
  const std::string huge(kMaxLineBytes + 1, ' ');
  EXPECT_NE(Rejected(huge).error.message.find("1 MiB"), std::string::npos);
}

TEST(JsonRpc, ResponsesOfTheWrongShapeAreErrorsNotExceptions) {
  // Found by fuzz_jsonrpc: value() threw on a "jsonrpc" that is a number.
  for (const char* line : {R"({"jsonrpc": 5, "method": "stop"})",
                           R"({"jsonrpc": "2.0", "id": 1, "error": {"code": "x", "message": 3}})",
                           R"({"jsonrpc": "2.0", "id": 1e400, "result": 1})", "[1]", ""}) {
    auto r = ParseResponse(line);
    if (r.ok()) {
      EXPECT_TRUE(r->error.has_value()) << line;
      EXPECT_EQ(r->error->code, kInternalError) << line;
    } else {
      EXPECT_EQ(r.error().code, ErrorCode::kParse) << line;
    }
  }
}

TEST(JsonRpc, RepliesRoundTrip) {
  auto ok = ParseResponse(ResultLine(json(4), json{{"state", "idle"}}));
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->id, 4);
  EXPECT_EQ((*ok->result)["state"], "idle");
  auto err = ParseResponse(ErrorLine(json("x"), {kBusy, "a job is running", json{{"job", 2}}}));
  ASSERT_TRUE(err.ok());
  EXPECT_EQ(err->error->code, kBusy);
  EXPECT_EQ(err->error->data["job"], 2);
  auto ev = ParseResponse(NotificationLine("event", json{{"topic", "position"}}));
  ASSERT_TRUE(ev.ok());
  ASSERT_TRUE(ev->event.has_value());
  EXPECT_EQ((*ev->event)["topic"], "position");
  EXPECT_FALSE(ParseResponse("nonsense").ok());
  // Invalid UTF-8 in a message is replaced, never thrown.
  EXPECT_NO_THROW(ErrorLine(json(1), {kInvalidParams, "bad \xff byte", nullptr}));
  EXPECT_EQ(json::parse(RequestLine(1, "status", json::object()))["method"], "status");
}

TEST(JsonRpc, MapsErrorCodes) {
  EXPECT_EQ(RpcCodeFor(ErrorCode::kBusy), kBusy);
  EXPECT_EQ(RpcCodeFor(ErrorCode::kLimit), kLimitExceeded);
  EXPECT_EQ(RpcCodeFor(ErrorCode::kTimeout), kHardwareTimeout);
  EXPECT_EQ(RpcCodeFor(ErrorCode::kChartNotFound), kChartNotFound);
  EXPECT_EQ(RpcCodeFor(ErrorCode::kNoConvergence), kCalibrationFailed);
}

}  // namespace
}  // namespace pthead::protocol
