// The systemd units as configured for this build: systemd-analyze verify
// prints nothing for them (it exits 0 even on errors, so its output is what
// counts), and the service's offline security exposure is 2.5 or better.
#include <gtest/gtest.h>

#include <string>

#include "test_support.h"

namespace {

using pthead::test::Outcome;
using pthead::test::Sh;

const std::string kUnits = PTHEAD_UNIT_DIR;

TEST(SystemdUnits, VerifyPrintsNothing) {
  const Outcome r =
      Sh("cd " + kUnits +
         " && SYSTEMD_LOG_COLOR=0 systemd-analyze verify ./ptheadd.socket ./ptheadd.service");
  EXPECT_EQ(r.out, "");
  EXPECT_EQ(r.code, 0);
}

TEST(SystemdUnits, ServiceExposureIsAtMostTwoAndAHalf) {
  const Outcome r =
      Sh("cd " + kUnits + " && systemd-analyze security --offline=yes ./ptheadd.service");
  // (No std::regex: GCC 12 warns inside it under AddressSanitizer.)
  const std::string label = "Overall exposure level for ptheadd.service: ";
  const size_t at = r.out.find(label);
  ASSERT_NE(at, std::string::npos) << r.out;
  const double level = std::stod(r.out.substr(at + label.size()));
  EXPECT_LE(level, 2.5) << r.out;
  RecordProperty("exposure", std::to_string(level));
}

}  // namespace
