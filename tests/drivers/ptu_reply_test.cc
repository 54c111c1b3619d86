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

TEST(PtuReply, LimitEventsRunIntoOtherOutputAreTakenOff) {
  std::string axes;
  EXPECT_EQ(TakeLimitEvents("!P* 1234", &axes), "* 1234");
  EXPECT_EQ(axes, "P");
  axes.clear();
  EXPECT_EQ(TakeLimitEvents("!T!T!P!P*", &axes), "*");
  EXPECT_EQ(axes, "TTPP");
  axes.clear();
  EXPECT_EQ(TakeLimitEvents("!T", &axes), "");
  EXPECT_EQ(axes, "T");
  axes.clear();
  // Errors are no events, nor is a word that begins with P or T.
  for (const char* other :
       {"! Illegal Command", "! Maximum allowable Pan position is 3090", "!Pan", "* 5", ""}) {
    EXPECT_EQ(TakeLimitEvents(other, &axes), other);
    EXPECT_EQ(axes, "") << other;
  }
}

TEST(PtuReply, ABannerOrAVerboseAnswerTellsOfAPowerCycle) {
  EXPECT_TRUE(IsPowerUpBanner("### Pan-Tilt Controller v3.0.4, (C)2010 FLIR"));
  EXPECT_TRUE(IsPowerUpBanner("Initializing...*"));
  EXPECT_FALSE(IsPowerUpBanner("* 0"));
  EXPECT_TRUE(IsVerboseAnswer("Current Pan position is 0"));
  EXPECT_FALSE(IsVerboseAnswer("0"));
  EXPECT_FALSE(IsVerboseAnswer("Pan-Tilt Controller v3.0.4"));  // V's terse answer
}

TEST(PtuReply, TheLimitModeInEitherFeedbackMode) {
  EXPECT_EQ(ParseLimitMode("Limit bounds are ENABLED (soft limits enabled)"), LimitMode::kFactory);
  EXPECT_EQ(ParseLimitMode("ENABLED"), LimitMode::kFactory);
  EXPECT_EQ(ParseLimitMode("Limit bounds are USER DEFINED (user limits enabled)"),
            LimitMode::kUser);
  EXPECT_EQ(ParseLimitMode("DISABLED"), LimitMode::kDisabled);
  EXPECT_EQ(ParseLimitMode("42"), std::nullopt);
  EXPECT_TRUE(IsEnabled("Continuous pan is ENABLED"));
  EXPECT_FALSE(IsEnabled("DISABLED"));
  EXPECT_FALSE(IsEnabled("* 5"));
}

}  // namespace
}  // namespace pthead::drivers
