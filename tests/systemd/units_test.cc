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
         " && SYSTEMD_LOG_COLOR=0 systemd-analyze verify ./ptheadd.socket ./ptheadd.service "
         "./pthead-check.service ./pthead-check.timer");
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

// Installed into a folder of the test's own: the service reaches USB3
// Vision cameras, and its Documentation= names a page that is installed.
TEST(SystemdUnits, InstalledUnitsNameInstalledDocsAndAllowUsbCameras) {
  const std::string root = pthead::test::TestPath("install").string();
  const Outcome installed =
      Sh(std::string("cmake --install ") + PTHEAD_BUILD_DIR + " --prefix " + root + " > /dev/null");
  ASSERT_EQ(installed.code, 0) << installed.out;
  const Outcome unit = Sh("cat " + root + "/lib/systemd/system/ptheadd.service");
  ASSERT_EQ(unit.code, 0);
  EXPECT_NE(unit.out.find("DeviceAllow=char-usb_device rw"), std::string::npos) << unit.out;
  const std::string key = "Documentation=file:";
  const size_t at = unit.out.find(key);
  ASSERT_NE(at, std::string::npos) << unit.out;
  std::string doc = unit.out.substr(at + key.size());
  doc = doc.substr(0, doc.find('\n'));
  const std::string prefix = PTHEAD_PREFIX;
  ASSERT_EQ(doc.rfind(prefix, 0), 0u) << doc;
  EXPECT_EQ(Sh("test -s " + root + doc.substr(prefix.size())).code, 0) << doc << " not installed";
  Sh("rm -rf " + root);
}

}  // namespace
