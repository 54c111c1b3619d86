// What a JSON text must not hold though nlohmann's parser takes it.
#include "pthead/json_text.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

namespace pthead {
namespace {

using namespace std::string_literals;

TEST(JsonText, FindsANulByteThatTheParserTakesForTheEnd) {
  const std::string line = "{\"a\":1}\0garbage"s;
  // What the check is for: nlohmann stops at the NUL and says nothing.
  EXPECT_EQ(nlohmann::json::parse(line), nlohmann::json({{"a", 1}}));
  ASSERT_TRUE(NulByte(line).has_value());
  EXPECT_EQ(*NulByte(line), 7u);
  EXPECT_FALSE(NulByte(R"({"a":"\u0000"})").has_value());  // escaped: fine
}

TEST(JsonText, NamesTheFirstMemberGivenTwiceByItsPath) {
  EXPECT_EQ(DuplicateMember(R"({"method":"move","params":{"pan_deg":1,"pan_deg":2}})"),
            "$.params.pan_deg");
  EXPECT_EQ(DuplicateMember(R"({"views":[{"a":1},{"a":1,"b":[1,2],"a":2}]})"), "$.views[1].a");
  EXPECT_EQ(DuplicateMember(R"({"x":[[1],[2,{"k":0,"k":1}]]})"), "$.x[1][1].k");
  EXPECT_EQ(DuplicateMember(R"({"id":1,"id":2})"), "$.id");
  // The same name in different objects, or as a value, is no duplicate.
  EXPECT_FALSE(DuplicateMember(R"({"a":{"a":1},"b":{"a":2},"c":["a","a"]})").has_value());
  EXPECT_FALSE(DuplicateMember(R"([1,{"a":1},{"a":2}])").has_value());
  EXPECT_FALSE(DuplicateMember("3").has_value());
}

}  // namespace
}  // namespace pthead
