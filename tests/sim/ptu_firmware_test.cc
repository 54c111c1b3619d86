// The simulated PTU firmware: its command set, and served over a pty with
// each fault.
#include "pthead/sim/ptu_firmware.h"

#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include "test_support.h"

namespace pthead::sim {
namespace {

FirmwareConfig Fast() {
  FirmwareConfig c;
  c.unit.time_scale = 50;
  c.unit.settle_ms = 0;
  c.unit.limits = {-3090, 3090, -907, 1800};
  c.reset_s = 1.0;
  return c;
}

TEST(PtuFirmware, StartsWithEchoAndVerboseFeedback) {
  PtuFirmware fw(Fast());
  // The wording of manual 4.3.3: "PR * 185.1428 seconds arc per Pan position".
  EXPECT_EQ(fw.Receive("PR "), "PR * 25.9200 seconds arc per Pan position\r\n");
  EXPECT_EQ(fw.Receive("ED "), "ED *\r\n");  // the echo of ED itself still comes
  EXPECT_EQ(fw.Receive("PP "), "* Current Pan position is 0\r\n");
  EXPECT_EQ(fw.Receive("FT "), "*\r\n");
  EXPECT_EQ(fw.Receive("TR "), "* 25.9200\r\n");
  EXPECT_EQ(fw.Receive("EE "), "*\r\n");          // EE arrives while echo is still off
  EXPECT_EQ(fw.Receive("PX "), "PX * 3090\r\n");  // echo back on, feedback still terse
}

TEST(PtuFirmware, EachAxisReportsItsOwnResolution) {
  FirmwareConfig c = Fast();
  c.unit.step = {0.0072, 46.2857 / 3600};
  PtuFirmware fw(c);
  ASSERT_EQ(fw.Receive("ED FT "), "ED *\r\n*\r\n");
  EXPECT_EQ(fw.Receive("PR "), "* 25.9200\r\n");
  EXPECT_EQ(fw.Receive("TR "), "* 46.2857\r\n");
}

TEST(PtuFirmware, SlavedModeHoldsMovesUntilAwait) {
  FirmwareConfig c = Fast();
  c.start_slaved = true;
  PtuFirmware fw(c);
  ASSERT_EQ(fw.Receive("ED FT "), "ED *\r\n*\r\n");
  EXPECT_EQ(fw.Receive("PP300 "), "*\r\n");
  EXPECT_EQ(fw.unit().Target().pan, 0);  // held
  EXPECT_EQ(fw.Receive("A "), "*\r\n");  // executed, and awaited
  EXPECT_EQ(fw.Receive("PP "), "* 300\r\n");
  EXPECT_EQ(fw.Receive("I PP-300 "), "*\r\n*\r\n");
  EXPECT_EQ(fw.unit().Target().pan, -300);  // immediate
}

TEST(PtuFirmware, ANetworkedUnitAnswersOnlyWhenSelected) {
  FirmwareConfig c = Fast();
  c.unit_id = 5;
  PtuFirmware fw(c);
  EXPECT_EQ(fw.Receive("ED FT PP100 "), "");  // broadcast: done, but silent
  EXPECT_EQ(fw.unit().Target().pan, 100);
  EXPECT_EQ(fw.Receive("_4 PP200 "), "");  // another unit's
  EXPECT_EQ(fw.unit().Target().pan, 100);
  EXPECT_EQ(fw.Receive("_5 "), "ED *\r\n*\r\n*\r\n");  // what it held
  EXPECT_EQ(fw.Receive("U "), "* 5\r\n");
}

TEST(PtuFirmware, LostSynchronyStopsHalfwayAndSaysSo) {
  FirmwareConfig c = Fast();
  c.faults.lose_sync_at_move = 1;
  PtuFirmware fw(c);
  ASSERT_EQ(fw.Receive("ED FT "), "ED *\r\n*\r\n");
  EXPECT_EQ(fw.Receive("PP1000 "), "*\r\n");
  EXPECT_EQ(fw.unit().Target().pan, 500);
  ASSERT_TRUE(fw.unit().AwaitStopped(std::chrono::milliseconds(5000)).ok());
  fw.Poll();
  // In front of the next reply, as real units run them into other output.
  EXPECT_EQ(fw.Receive("PP "), "!P* 500\r\n");
  EXPECT_EQ(fw.Receive("PP "), "* 500\r\n");
}

TEST(PtuFirmware, AnswersTheCommandSubset) {
  PtuFirmware fw(Fast());
  ASSERT_EQ(fw.Receive("ED FT CI "), "ED *\r\n*\r\n*\r\n");
  EXPECT_EQ(fw.Receive("PX "), "* 3090\r\n");
  EXPECT_EQ(fw.Receive("PN "), "* -3090\r\n");
  EXPECT_EQ(fw.Receive("TX "), "* 1800\r\n");
  EXPECT_EQ(fw.Receive("TN "), "* -907\r\n");
  EXPECT_EQ(fw.Receive("PS1500 PA6000 PS PA "), "*\r\n*\r\n* 1500\r\n* 6000\r\n");
  EXPECT_EQ(fw.Receive("TP694 A TP "), "*\r\n*\r\n* 694\r\n");
  EXPECT_EQ(fw.Receive("PO100\rPO-50\rA\rPP\r"), "*\r\n*\r\n*\r\n* 50\r\n");
  EXPECT_EQ(fw.Receive("V ").substr(0, 24), "* Pan-Tilt Controller v3");
  EXPECT_EQ(fw.Receive("XY "), "! Illegal Command\r\n");
  EXPECT_EQ(fw.Receive("PPabc "), "! Illegal Command Argument\r\n");
  EXPECT_EQ(fw.Receive("PS0 "), "! Illegal Command Argument\r\n");
  EXPECT_EQ(fw.Receive("H "), "*\r\n");
}

TEST(PtuFirmware, LimitsInTheUnitsOwnWords) {
  PtuFirmware fw(Fast());
  ASSERT_EQ(fw.Receive("ED "), "ED *\r\n");
  EXPECT_EQ(fw.Receive("PP4000 "), "! Maximum allowable Pan position is 3090\r\n");
  EXPECT_EQ(fw.Receive("TP-1000 "), "! Minimum allowable Tilt position is -907\r\n");
  // With limits disabled the axis runs into its hard limit and says so.
  EXPECT_EQ(fw.Receive("LD PP4000 A "), "*\r\n*\r\n*\r\n");
  fw.Poll();
  EXPECT_EQ(fw.Receive("PP "), "!P* Current Pan position is 3090\r\n");
}

TEST(PtuFirmware, ResetHomesAndAnnouncesIt) {
  PtuFirmware fw(Fast());
  ASSERT_EQ(fw.Receive("ED FT PP1000 A "), "ED *\r\n*\r\n*\r\n*\r\n");
  EXPECT_EQ(fw.Receive("R "), "!T!T!P!P*\r\n");
  EXPECT_EQ(fw.Receive("PP "), "* 0\r\n");
}

TEST(PtuFirmware, APowerUpInRdKeepsNoPositionAndRefusesMovesUntilAReset) {
  FirmwareConfig c = Fast();
  c.reset_on_power_up = false;
  PtuFirmware fw(c);
  ASSERT_EQ(fw.Receive("ED FT PS1500 PP1000 A "), "ED *\r\n*\r\n*\r\n*\r\n*\r\n");
  const std::string banner = fw.PowerUp();
  EXPECT_EQ(banner.rfind("### Pan-Tilt Controller", 0), 0u) << banner;
  EXPECT_NE(banner.find("Initializing...*\r\n"), std::string::npos) << banner;
  // Echo and verbose again, the counter at 0 where the axis stands, the
  // speed as saved, and moves refused.
  EXPECT_EQ(fw.Receive("PP "), "PP * Current Pan position is 0\r\n");
  EXPECT_EQ(fw.Receive("ED FT PS "),
            "ED *\r\n*\r\n* " + std::to_string(std::lround(c.unit.pan.speed_steps_s)) + "\r\n");
  EXPECT_EQ(fw.Receive("PP100 "), "! Axis Error\r\n");
  EXPECT_EQ(fw.unit().Target().pan, 1000);
  EXPECT_EQ(fw.Receive("R "), "!T!T!P!P*\r\n");
  EXPECT_EQ(fw.Receive("PP100 A PP "), "*\r\n*\r\n* 100\r\n");
  EXPECT_EQ(fw.unit().Target().pan, 100);
}

TEST(PtuFirmware, APowerUpInReHomesAndSaysSo) {
  PtuFirmware fw(Fast());  // RE: the factory's setting is assumed
  ASSERT_EQ(fw.Receive("ED FT PP1000 A "), "ED *\r\n*\r\n*\r\n*\r\n");
  const std::string banner = fw.PowerUp();
  EXPECT_NE(banner.find("Initializing...!T!T!P!P*\r\n"), std::string::npos) << banner;
  EXPECT_EQ(fw.Receive("ED FT PP "), "ED *\r\n*\r\n* 0\r\n");
  EXPECT_EQ(fw.unit().Target().pan, 0);
  EXPECT_EQ(fw.Receive("RD PP10 "), "*\r\n*\r\n");  // the mode is the host's to set
}

TEST(PtuFirmware, WithHoldPowerOffAnAxisAtRestFallsToADetent) {
  FirmwareConfig c = Fast();
  c.hold_power = drivers::HoldPower::kOff;
  PtuFirmware fw(c);
  ASSERT_EQ(fw.Receive("ED FT PH "), "ED *\r\n*\r\n* OFF\r\n");
  EXPECT_EQ(fw.Receive("PP501 A "), "*\r\n*\r\n");
  fw.Poll();
  ASSERT_TRUE(fw.unit().AwaitStopped(std::chrono::milliseconds(5000)).ok());
  EXPECT_EQ(fw.unit().Position()->pan, 504);  // the true angle, at the detent
  EXPECT_EQ(fw.Receive("PP "), "* 501\r\n");  // the counter never knew
  EXPECT_EQ(fw.Receive("PHR TH THL TH "), "*\r\n* OFF\r\n*\r\n* LOW\r\n");
}

// The host's end of the line, as a serial driver opens it.
class Host {
 public:
  explicit Host(const std::string& device) {
    fd_ = ::open(device.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC);
    if (fd_ >= 0) {
      termios t{};
      ::tcgetattr(fd_, &t);
      ::cfmakeraw(&t);
      ::cfsetspeed(&t, B9600);
      ::tcsetattr(fd_, TCSANOW, &t);
    }
  }
  ~Host() {
    if (fd_ >= 0) ::close(fd_);
  }
  [[nodiscard]] bool ok() const { return fd_ >= 0; }
  void Send(const std::string& s) const {
    ASSERT_EQ(::write(fd_, s.data(), s.size()), static_cast<ssize_t>(s.size()));
  }
  // Reads until `lines` CR LF arrive or `timeout_ms` passes; "<EOF>" when the line dropped.
  std::string Read(int lines, int timeout_ms) const {
    std::string got;
    for (int waited = 0; waited < timeout_ms;) {
      int n = 0;
      for (size_t p = 0; (p = got.find("\r\n", p)) != std::string::npos; p += 2) ++n;
      if (n >= lines) break;
      pollfd p{fd_, POLLIN, 0};
      const int r = ::poll(&p, 1, 10);
      waited += 10;
      if (r > 0 && (p.revents & POLLIN)) {
        char buf[256];
        const ssize_t k = ::read(fd_, buf, sizeof buf);
        if (k <= 0) return got + "<EOF>";
        got.append(buf, static_cast<size_t>(k));
      } else if (r > 0 && (p.revents & (POLLHUP | POLLERR))) {
        return got + "<EOF>";
      }
    }
    return got;
  }

 private:
  int fd_ = -1;
};

class ServedPtuTest : public ::testing::Test {
 protected:
  static std::string Link() { return pthead::test::TestPath(".link").string(); }
};

TEST_F(ServedPtuTest, ServesTheCommandSetOverAPty) {
  auto ptu = ServedPtu::Start(Fast(), Link());
  ASSERT_TRUE(ptu.ok()) << ptu.error().message;
  Host host((*ptu)->device());
  ASSERT_TRUE(host.ok());
  host.Send("ED ");
  EXPECT_EQ(host.Read(1, 1000), "ED *\r\n");
  host.Send("FT PP694 TP-694 A PP TP ");
  EXPECT_EQ(host.Read(6, 3000), "*\r\n*\r\n*\r\n*\r\n* 694\r\n* -694\r\n");
}

TEST_F(ServedPtuTest, FaultsDropGarbleDelayAndHangUp) {
  FirmwareConfig c = Fast();
  c.faults.drop_every = 2;
  c.faults.corrupt_every = 3;
  auto ptu = ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  Host host((*ptu)->device());
  host.Send("ED ");
  EXPECT_EQ(host.Read(1, 1000), "ED *\r\n");  // reply 1
  host.Send("PN ");
  EXPECT_EQ(host.Read(1, 200), "");  // reply 2: dropped
  host.Send("PX ");
  const std::string garbled = host.Read(1, 1000);  // reply 3: corrupted
  ASSERT_FALSE(garbled.empty());
  EXPECT_EQ(garbled.find("Maximum"), std::string::npos) << garbled;

  FirmwareConfig slow = Fast();
  slow.faults.delay_ms = 300;
  auto late = ServedPtu::Start(slow, Link() + "-late");
  ASSERT_TRUE(late.ok());
  Host h2((*late)->device());
  h2.Send("ED ");
  EXPECT_EQ(h2.Read(1, 100), "");  // nothing yet: the unit answers 300 ms late
  EXPECT_EQ(h2.Read(1, 1000), "ED *\r\n");

  FirmwareConfig drop = Fast();
  drop.faults.hang_up_after = 2;
  auto gone = ServedPtu::Start(drop, Link() + "-gone");
  ASSERT_TRUE(gone.ok());
  Host h3((*gone)->device());
  h3.Send("ED PP1000 ");
  const std::string last = h3.Read(3, 1000);
  EXPECT_NE(last.find("<EOF>"), std::string::npos) << last;
  EXPECT_FALSE(std::filesystem::exists((*gone)->device()));
}

TEST_F(ServedPtuTest, HangsUpMidMoveAndComesBackAtTheSamePath) {
  FirmwareConfig c = Fast();
  c.unit.time_scale = 1;  // a slow move
  auto ptu = ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  {
    Host host((*ptu)->device());
    host.Send("ED FT PP3000 ");
    EXPECT_EQ(host.Read(3, 1000), "ED *\r\n*\r\n*\r\n");
    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // about 40 steps in
    (*ptu)->HangUp();
    EXPECT_NE(host.Read(1, 500).find("<EOF>"), std::string::npos);
  }
  ASSERT_TRUE((*ptu)->Replug().ok());
  Host again((*ptu)->device());
  ASSERT_TRUE(again.ok());
  again.Send("H PP ");  // the unit kept moving while unplugged
  const std::string reply = again.Read(2, 1000);
  ASSERT_EQ(reply.substr(0, 3), "*\r\n");
  EXPECT_GT(std::stol(reply.substr(5)), 0);
}

TEST_F(ServedPtuTest, AFaultyCableComesBackByItself) {
  FirmwareConfig c = Fast();
  c.faults.hang_up_after = 2;
  c.faults.replug_after_ms = 200;
  auto ptu = ServedPtu::Start(c, Link());
  ASSERT_TRUE(ptu.ok());
  {
    Host host((*ptu)->device());
    host.Send("ED PP1000 ");
    EXPECT_NE(host.Read(3, 1000).find("<EOF>"), std::string::npos);
  }
  EXPECT_FALSE(std::filesystem::exists((*ptu)->device()));
  for (int i = 0; i < 100 && !std::filesystem::exists((*ptu)->device()); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  Host again((*ptu)->device());
  ASSERT_TRUE(again.ok());
  again.Send("FT PP ");
  const std::string reply = again.Read(2, 1000);
  ASSERT_EQ(reply.substr(0, 5), "*\r\n* ") << reply;  // the unit kept its state: moving to 1000
  EXPECT_GT(std::stol(reply.substr(5)), 0);
}

}  // namespace
}  // namespace pthead::sim
