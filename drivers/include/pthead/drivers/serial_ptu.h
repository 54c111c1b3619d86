// The FLIR / Directed Perception PTU over a serial line (libserial 1.0).
//
// The unit starts with echo and verbose feedback on: Open turns both off
// (ED, FT), then reads the resolution (PR, TR) and limits (PN PX TN TX).
// Every failure is an Error naming the command and what the unit answered,
// and leaves the axes halted (best effort). A hang-up is kDeviceGone, never
// a dead daemon; the next call reopens the device.
#pragma once

#include <memory>
#include <mutex>
#include <string>

#include "pthead/drivers/pan_tilt_unit.h"

namespace LibSerial {
class SerialPort;
}

namespace pthead::drivers {

struct SerialPtuConfig {
  std::string device;  // /dev/ttyUSB0
  int baud = 9600;     // 9600, 19200, 38400, 57600 or 115200
  int reply_timeout_ms = 1000;
  int reset_timeout_ms = 60000;  // R homes both axes: seconds
};

class SerialPtu : public PanTiltUnit {
 public:
  explicit SerialPtu(SerialPtuConfig config);
  ~SerialPtu() override;

  Status Open() override;
  Result<Steps> Position() override;
  Status MoveTo(const Steps& target) override;
  // Polls the positions (PP, TP) until the target is reached or the axes
  // stop short: the unit queues commands behind A, and Halt must not wait.
  Status AwaitStopped(std::chrono::milliseconds timeout) override;
  Status Halt() override;
  // PS, TS (steps a second) and PA, TA (steps a second squared).
  Status SetSpeeds(const AxisSpeed& pan, const AxisSpeed& tilt) override;
  Status Home() override;
  [[nodiscard]] double StepDegrees() const override;
  [[nodiscard]] StepLimits Limits() const override;
  [[nodiscard]] std::string Describe() const override;

 private:
  // Sends one command and returns its reply without "* "; kLimit, kParse,
  // kTimeout or kDeviceGone otherwise. Needs mu_.
  Result<std::string> Command(const std::string& command, int timeout_ms);
  Result<long> Query(const std::string& command);
  Status Connect();                        // needs mu_
  [[nodiscard]] bool LineDropped() const;  // needs mu_: the line hung up (POLLHUP)
  void Abandon();                          // needs mu_: drop a port whose line is gone
  void HaltQuietly();                      // needs mu_

  SerialPtuConfig config_;
  mutable std::mutex mu_;
  std::unique_ptr<LibSerial::SerialPort> port_;
  double step_deg_ = 0.0072;
  StepLimits limits_;
  Steps target_;
  std::string version_;
};

}  // namespace pthead::drivers
