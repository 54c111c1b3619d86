// The FLIR / Directed Perception PTU over a serial line (libserial 1.0), or
// an Ethernet unit (PTU-E46, D48E) over TCP: the same ASCII protocol, the
// same timeouts, and a dropped connection is a hang-up.
//
// Open ends any half-received command with a lone delimiter, drains what the
// unit has to say (a power-up banner, stale replies), selects the unit's
// network id if it has one, turns echo and verbose feedback off (ED, FT),
// confirms that with a query, puts the unit in immediate execution (I) and
// independent control (CI) with limits enforced (LE) unless a site set its
// own (LU, kept), then reads each axis's resolution (PR, TR) and the limits
// (PN PX TN TX, and PNU PXU TNU TXU under LU; none on pan with PCE). docs/drivers.md lists
// each real behaviour this handles and where it comes from.
//
// Every failure is an Error naming the command and what the unit answered,
// and leaves the axes halted (best effort). A hang-up is kDeviceGone, never
// a dead daemon; the next call reopens the device. An asynchronous "!P" or
// "!T" (a limit hit with limits enforced: the unit lost synchrony) latches a
// kMotorFault that fails every move and position query until Home. So
// does a power cycle with the line up (its banner, an echo or a verbose
// reply in mid-session) unless the unit homed itself; either way the
// handshake and the speeds are redone.
//
// Threads: every method may be called from any thread. Halt never waits for
// another call (it writes "H" on the line between the others' commands);
// the others take turns on the line, and Home holds it for the whole reset.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include "pthead/drivers/pan_tilt_unit.h"
#include "pthead/drivers/ptu_reply.h"

namespace pthead::drivers {

class PtuLine;

// What the driver does with the axes' hold power at connect: sets regular
// or low hold, or keeps what it finds, refusing a unit with hold off.
enum class HoldSetting { kRegular, kLow, kKeep };
inline constexpr Named<HoldSetting> kHoldSettingNames[] = {
    {HoldSetting::kRegular, "regular"}, {HoldSetting::kLow, "low"}, {HoldSetting::kKeep, "keep"}};

struct SerialPtuConfig {
  std::string device;  // /dev/ttyUSB0, or tcp:HOST:PORT for an Ethernet unit
  int baud = 9600;     // 9600, 19200, 38400, 57600 or 115200 (serial only)
  int unit_id = 0;     // the unit's network id (manual 7.3): 0 for a unit on its own line
  int reply_timeout_ms = 1000;
  int profile_timeout_ms = 10000;  // PS TS PA TA: the unit recomputes its ramps
  int reset_timeout_ms = 60000;    // R homes both axes: seconds
  HoldSetting hold_power = HoldSetting::kRegular;
};

class SerialPtu : public PanTiltUnit {
 public:
  explicit SerialPtu(SerialPtuConfig config);
  ~SerialPtu() override;

  Status Open() override;
  Result<Steps> Position() override;
  Status MoveTo(const Steps& target) override;
  // Polls the positions (PP, TP) until the target is reached or the axes
  // stop short (stand still for longer than the speeds in force allow):
  // the unit queues commands behind A, and Halt must not wait.
  Status AwaitStopped(std::chrono::milliseconds timeout) override;
  Status Halt() override;
  // PS, TS (steps a second) and PA, TA (steps a second squared), each with
  // profile_timeout_ms; kBusy while a move is under way; kInvalidArgument,
  // naming the unit's range, for a speed outside PL..PU or TL..TU.
  Status SetSpeeds(const AxisSpeed& pan, const AxisSpeed& tilt) override;
  Result<PanTiltSpeeds> Speeds() override;
  Status Home() override;
  [[nodiscard]] StepSize Resolution() const override;
  [[nodiscard]] StepLimits Limits() const override;
  [[nodiscard]] std::string Describe() const override;

 private:
  // Sends one command and returns its reply without "* "; kLimit, kParse,
  // kTimeout or kDeviceGone otherwise. Needs mu_.
  Result<std::string> Command(const std::string& command, int timeout_ms);
  Result<long> Query(const std::string& command);  // needs mu_
  // Reads the next reply line to `command`, passing over asynchronous
  // messages and the replies owed to halts written before it. Needs mu_.
  Result<std::string> ReadReply(const std::string& command, int timeout_ms, int halts_before);
  // Reads whatever the unit sent unasked until the line is quiet for
  // `quiet_ms`; latches a lost synchrony. Needs mu_.
  void Drain(int quiet_ms);
  // One line the unit sent unasked or between replies, its leading limit
  // events taken off (and latched as a lost synchrony, but while `homing`):
  // true if nothing is left, or it was a halt's reply or a power-up banner
  // (power_cycled_), and so not a reply to the command awaited. Needs mu_.
  bool Unasked(std::string* line, int* halts_before, bool homing);
  // After a power cycle (power_cycled_): waits for the unit to finish
  // powering up, redoes the handshake and the speeds, reads the unit, and
  // latches "home it" unless the unit homed itself (reset mode RE). Needs mu_.
  Status Recover();
  Error PowerCycled(const std::string& command);
  // Writes to the line; returns the halts written before these bytes whose
  // replies have not been read. Needs mu_; takes line_mu_.
  Result<int> Send(const std::string& bytes);
  Status Connect();                    // needs mu_
  Status Handshake();                  // needs mu_: Greet, with banners and echoes expected
  Status Greet();                      // needs mu_: echo off, terse, confirmed
  Status ReadUnit();                   // needs mu_: resolution, limits, version
  Status EnforceLimits();              // needs mu_: the user's limits kept, else the factory's (LE)
  Status SetHoldPower();               // needs mu_: PH, TH as config_.hold_power says
  Result<PanTiltSpeeds> ReadSpeeds();  // needs mu_: PS TS PA TA, kept in profile_
  Status ReadSpeedLimits();            // needs mu_: PL PU TL TU, when the unit has them
  // kInvalidArgument naming the axis's range when `speed` is outside it.
  Status CheckSpeed(const char* axis, const char* ops, long speed) const;  // needs mu_
  // How long an axis may stand still short of its target before it counts
  // as stalled, from the speeds in force. Needs mu_.
  [[nodiscard]] std::chrono::milliseconds StallAfter() const;
  Result<StepLimits> ReadLimits(const StepSize& step);  // needs mu_
  // A silent unit may be a networked one (manual 7.3.2): asks every id
  // its id, and names the one that answers. Needs mu_.
  Error Silent(const std::string& what);
  Status Faulted() const;                  // needs mu_: the latched fault, if any
  [[nodiscard]] bool LineDropped() const;  // needs mu_: the line hung up
  void Abandon();                          // needs mu_: drop a port whose line is gone
  Error Gone(const std::string& command, const std::string& why);  // needs mu_: abandons

  SerialPtuConfig config_;
  // mu_: one command (or the whole reset) at a time on the line.
  mutable std::mutex mu_;
  // line_mu_: the port's existence and its writes; held only for a write,
  // never across a wait, so that Halt gets through at once.
  mutable std::mutex line_mu_;
  std::unique_ptr<PtuLine> line_;  // the serial port or the TCP stream
  int halt_replies_owed_ = 0;      // under line_mu_: halts written, replies not yet read
  std::atomic<std::uint64_t> halts_{0};
  bool suspect_ = false;       // a reply timed out: it may still come, so drain first
  std::string fault_;          // a latched lost synchrony or power cycle, cleared by Home
  bool power_cycled_ = false;  // a banner or echo seen since the handshake: Recover
  bool handshaking_ = false;   // in Handshake, which expects both
  std::string power_up_line_;  // the banner line seen, if any
  int power_cycles_ = 0;       // recovered from, so far
  std::optional<std::pair<AxisSpeed, AxisSpeed>> speeds_;  // as SetSpeeds last set them
  PanTiltSpeeds profile_;                                  // the speeds in force, as read or set
  // Each axis's [lowest, highest] speed (PL PU, TL TU), when the unit says.
  std::optional<std::array<std::pair<long, long>, 2>> speed_limits_;
  StepSize step_;
  StepLimits limits_;
  Steps target_;
  std::uint64_t halts_at_move_ = 0;
  std::string version_;
  // Written under mu_, read by Describe from any thread.
  std::atomic<LimitMode> limit_mode_{LimitMode::kFactory};  // as EnforceLimits found it
  std::atomic<bool> continuous_pan_{false};
};

}  // namespace pthead::drivers
