#include "pthead/drivers/ptu_reply.h"

#include <gtest/gtest.h>

namespace pthead::drivers {
namespace {

TEST(PtuReply, EachForm) {
  EXPECT_EQ(*ParsePtuReply("PP", "* 3200"), "3200");
  EXPECT_EQ(*ParsePtuReply("PP100", "*"), "");
  const auto limit = ParsePtuReply("PP4000", "! Maximum allowable Pan position is 3090");
  ASSERT_FALSE(limit.ok());
  EXPECT_EQ(limit.error().code, ErrorCode::kLimit);
  EXPECT_EQ(limit.error().message,
            "the PTU refused PP4000: Maximum allowable Pan position is 3090");
  const auto illegal = ParsePtuReply("XX", "! Illegal Command");
  EXPECT_EQ(illegal.error().code, ErrorCode::kInvalidArgument);
  const auto garbled = ParsePtuReply("TP", "#@!");
  EXPECT_EQ(garbled.error().code, ErrorCode::kParse);
  EXPECT_EQ(garbled.error().message, "the PTU answered '#@!' to TP: not a PTU reply");
}

TEST(PtuReply, Numbers) {
  EXPECT_EQ(*ParsePtuNumber("PP", "-907"), -907);
  for (const char* bad : {"", "12a", "1 2", "99999999999999999999999", "-", "0x10"}) {
    EXPECT_EQ(ParsePtuNumber("PP", bad).error().code, ErrorCode::kParse) << bad;
  }
  EXPECT_EQ(TrimPtu("  * 5 \r\n"), "* 5");
}

}  // namespace
}  // namespace pthead::drivers
