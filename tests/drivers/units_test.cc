#include <gtest/gtest.h>

#include "pthead/drivers/camera.h"
#include "pthead/drivers/pan_tilt_unit.h"

namespace pthead::drivers {
namespace {

// conventions.md: at 0.0072 degrees a step, 5 degrees is 694.44 steps, so
// the head stops at 694 (4.9968 degrees), not 700.
TEST(Units, FiveDegreesIs694Steps) {
  EXPECT_EQ(StepsFromDegrees(5.0, 0.0072), 694);
  EXPECT_NEAR(DegreesFromSteps(694, 0.0072), 4.9968, 1e-12);
  EXPECT_EQ(StepsFromDegrees(-5.0, 0.0072), -694);
  EXPECT_EQ(StepsFromDegrees(0.0036, 0.0072), 1);  // halves round away from zero
}

TEST(Units, LimitsContainTheirEdges) {
  const StepLimits l{-3090, 3090, -907, 604};
  EXPECT_TRUE(l.Contains({3090, 604}));
  EXPECT_FALSE(l.Contains({3091, 0}));
  EXPECT_FALSE(l.Contains({0, -908}));
}

TEST(Units, MonotonicClockAdvances) {
  const auto a = MonotonicNowNs();
  const auto b = MonotonicNowNs();
  EXPECT_GT(a, 0);
  EXPECT_GE(b, a);
}

}  // namespace
}  // namespace pthead::drivers
