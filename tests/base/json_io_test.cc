// The generic JSON readers: each error names the member by its path, says
// what was expected and what was there.
#include "pthead/json_io.h"

#include <gtest/gtest.h>

#include <climits>

namespace pthead::json_io {
namespace {

using nlohmann::json;

TEST(JsonIo, PathsNameMembersAndElements) {
  EXPECT_EQ(MemberPath("cfg.json: $", "sim"), "cfg.json: $.sim");
  EXPECT_EQ(ElementPath("cfg.json: $.views", 2), "cfg.json: $.views[2]");
}

TEST(JsonIo, AnUnknownMemberIsNamedWithTheNearestKnownOne) {
  const json j = {{"pan_deg", 1}, {"tlt_deg", 2}};
  const Status s = OnlyKnownMembers(j, "f: $", {"pan_deg", "tilt_deg"});
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().code, ErrorCode::kParse);
  EXPECT_EQ(s.error().message,
            "f: $.tlt_deg: unknown member; did you mean tilt_deg? (known: pan_deg, tilt_deg)");
  EXPECT_TRUE(OnlyKnownMembers({{"pan_deg", 1}}, "f: $", {"pan_deg", "tilt_deg"}));
  // Far from every known name: no guess.
  auto far = FirstUnknownMember({{"zzzzzz", 1}}, {"pan_deg"});
  ASSERT_TRUE(far.has_value());
  EXPECT_EQ(far->name, "zzzzzz");
  EXPECT_EQ(far->nearest, "");
}

TEST(JsonIo, ThePublicFormatsTakeNewMembersButNotMisspeltOnes) {
  const std::initializer_list<std::string_view> known = {"pan_steps", "tilt_steps"};
  EXPECT_TRUE(NoMisspeltMembers({{"pan_steps", 1}, {"exposure_us", 2}}, "s: $", known));
  const Status s = NoMisspeltMembers({{"til_steps", 1}}, "s: $", known);
  ASSERT_FALSE(s);
  EXPECT_NE(s.error().message.find("did you mean tilt_steps?"), std::string::npos);
}

TEST(JsonIo, NumbersAreCheckedForTypeFinitenessAndRange) {
  EXPECT_EQ(*NumberIn(json(0.5), "w", 0, 1), 0.5);
  const auto big = NumberIn(json(2), "w", 0, 1);
  ASSERT_FALSE(big);
  EXPECT_EQ(big.error().message, "w: expected a number from 0 to 1, got 2");
  EXPECT_EQ(Number(json("1"), "w").error().message, "w: expected a number, got a string");
  EXPECT_FALSE(Integer(json(1.5), "w"));
  EXPECT_FALSE(Integer(json(static_cast<unsigned long>(LONG_MAX) + 1), "w"));
  EXPECT_EQ(NumberText(1e308), "1e+308");
  EXPECT_EQ(NumberText(0.25), "0.25");
}

TEST(JsonIo, OptionalMembersAreLeftAloneWhenAbsent) {
  int n = 7;
  double x = 0.5;
  EXPECT_TRUE(OptionalInteger(json::object(), "views", "$", 3, 16, &n));
  EXPECT_TRUE(OptionalNumber(json::object(), "x", "$", 0, 1, &x));
  EXPECT_EQ(n, 7);
  EXPECT_EQ(x, 0.5);
  EXPECT_TRUE(OptionalInteger({{"views", 9}}, "views", "$", 3, 16, &n));
  EXPECT_EQ(n, 9);
  const Status s = OptionalInteger({{"views", 20}}, "views", "$", 3, 16, &n);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message, "$.views: expected an integer from 3 to 16, got 20");
  EXPECT_EQ(n, 9);
  EXPECT_EQ(Member(json::object(), "chart", "$").error().code, ErrorCode::kParse);
}

enum class Fruit { kApple, kPear };
constexpr Named<Fruit> kFruitNames[] = {{Fruit::kApple, "apple"}, {Fruit::kPear, "pear"}};

TEST(JsonIo, ANamedMemberIsOneOfItsTablesNames) {
  Fruit f = Fruit::kApple;
  EXPECT_TRUE(OptionalNamed(json::object(), "fruit", "$", kFruitNames, &f));
  EXPECT_EQ(f, Fruit::kApple);
  EXPECT_TRUE(OptionalNamed({{"fruit", "pear"}}, "fruit", "$", kFruitNames, &f));
  EXPECT_EQ(f, Fruit::kPear);
  const Status s = OptionalNamed({{"fruit", "plum"}}, "fruit", "$", kFruitNames, &f);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.error().message, "$.fruit: expected \"apple\" or \"pear\", got a string");
}

TEST(JsonIo, ParseTextRefusesWhatTheParserLetsThrough) {
  EXPECT_TRUE(ParseText(R"({"a":1})", "f.json"));
  const auto twice = ParseText(R"({"a":1,"a":2})", "f.json");
  ASSERT_FALSE(twice);
  EXPECT_EQ(twice.error().message, "f.json: $.a appears twice; keep one of them");
  const auto bad = ParseText("{", "f.json");
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().message.rfind("f.json: not valid JSON (", 0), 0u);
  EXPECT_FALSE(ParseText(std::string("{}\0x", 4), "f.json"));
}

}  // namespace
}  // namespace pthead::json_io
