// A simulated FLIR / Directed Perception PTU firmware: the ASCII command
// subset of docs/drivers.md, over a pseudo-terminal, with a simulated unit
// behind it. A test fixture for the real serial driver (and `pthead-sim-ptu`
// serves one on its own).
//
// As on the real unit, echo and verbose feedback are on at power-up.
// Commands end with a space, CR or LF; replies end with CR LF: "*" or
// "* value" on success, "! message" on error, asynchronous "!P" / "!T" when
// an axis hits its limit, sent in front of the next reply ("!P* 1234"),
// "!T!T!P!P*" after a reset. A power cycle with the line up (PowerCycle)
// brings back echo, verbose replies and the saved speeds, with the banner;
// in reset mode RE the unit homes, in RD its counter restarts where the axes
// stand and moves answer "! Axis Error" until R. Each axis has its own
// resolution (PR, TR); a unit in slaved mode (S) holds position commands
// until A; a networked unit (unit_id) executes what is broadcast or sent to
// its id and answers only while selected (_<id>). docs/drivers.md cites the
// source of each behaviour and says which are assumptions.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <thread>

#include "pthead/drivers/ptu_reply.h"
#include "pthead/result.h"
#include "pthead/sim/pan_tilt.h"

namespace pthead::sim {

struct FirmwareFaults {
  int drop_every = 0;           // drop every n-th reply (0: none)
  int delay_reply = 0;          // delay only the n-th reply, by delay_ms (0: delay every reply)
  int corrupt_every = 0;        // garble every n-th reply
  int delay_ms = 0;             // wait this long before every reply
  int hang_up_after = 0;        // hang up after this many commands (0: never)
  int replug_after_ms = 0;      // then come back on a new pty this much later (0: stay gone)
  std::string pending;          // bytes a previous host left half-sent ("PP12")
  int lose_sync_at_move = 0;    // the n-th move stops halfway and the unit says !P or !T
  int reset_narrows_steps = 0;  // each reset finds every limit this much further in
  int power_cycle_after = 0;    // after this many commands the power goes (the line stays up)
  int power_off_ms = 300;       // for this long: what the host sends meanwhile is lost
};

struct FirmwareConfig {
  SimPanTiltConfig unit;          // its step sizes are the reported resolutions (PR, TR)
  double reset_s = 1.5;           // how long R (reset and home) takes, before time_scale
  int power_up_ms = 0;            // after Start: input ignored, then the banner
  bool start_slaved = false;      // a previous host left it in slaved execution (S)
  int unit_id = 0;                // its network id (0: a lone unit, always answers)
  int profile_change_ms = 0;      // PS TS PA TA take this long to answer (ramp tables)
  bool reset_on_power_up = true;  // RE (true) or RD: whether a power-up homes the axes
  // The position limit mode a previous host left (L: LE, LU or LD), the
  // user limits (PNU PXU TNU TXU; the unit's own limits when not set) and
  // continuous pan (PCE: no pan limits at all).
  drivers::LimitMode limit_mode = drivers::LimitMode::kFactory;
  std::optional<drivers::StepLimits> user_limits;
  bool continuous_pan = false;
  // Both axes' power at rest (PH, TH). With it off an axis at rest falls to
  // the nearest full-step detent, every `detent_steps` positions.
  drivers::HoldPower hold_power = drivers::HoldPower::kRegular;
  int detent_steps = 7;
  // The speeds each axis takes (PL..PU, TL..TU, positions a second): PS
  // and TS outside them are refused.
  int min_speed_steps_s = 0, max_speed_steps_s = 4000;
  FirmwareFaults faults;
};

// The command interpreter, without I/O: bytes in, bytes out.
class PtuFirmware {
 public:
  explicit PtuFirmware(FirmwareConfig config);
  // Bytes from the host; the bytes the unit sends back (echo, replies).
  // Blocks for A (await) and R (reset) as the unit does.
  std::string Receive(std::string_view bytes);
  // Notes the limit events that became due ("!P" when a move into a limit
  // ends); they go out in front of the next reply, as on real units.
  void Poll();
  // Power back after a loss: the saved settings, and the banner to print
  // (after the homing, in RE). Blocks for the homing.
  std::string PowerUp();
  [[nodiscard]] int commands() const { return commands_; }
  [[nodiscard]] drivers::LimitMode limit_mode() const { return limit_mode_; }
  [[nodiscard]] drivers::HoldPower hold_power(int axis) const { return hold_[axis]; }
  SimPanTiltUnit& unit() { return unit_; }

 private:
  std::string Execute(const std::string& command);
  std::string Ok(const std::string& verbose, const std::string& terse) const;
  std::string Position(char axis, bool absolute, const std::string& arg);
  std::string Reset();
  void Home();  // both axes to their home; the counter is the true position again
  // PR, TR (resolution) and PN, PX, TN, TX (limits): their answer.
  std::string Query(const std::string& command) const;
  // PH TH (query), PHR PHL PHO THR THL THO (set).
  std::string Hold(const std::string& command);
  // An axis at rest with hold power off falls to its detent.
  void FallToDetents();
  // L, LE, LU, LD; PNU PXU TNU TXU (query or set); PC, PCE, PCD.
  std::string Limits(const std::string& command);
  // The limits moves are held to: the user's under LU, else the unit's.
  [[nodiscard]] const drivers::StepLimits& InUse() const;
  // PS, TS (speed) and PA, TA (acceleration): the query, or the new value;
  // PL, PU, TL, TU: the speed limits.
  std::string Profile(const std::string& op, const std::string& arg);
  // Whether the unit answers (a lone unit, or its id selected), and acts.
  [[nodiscard]] bool Talks() const;
  [[nodiscard]] bool Acts() const;
  // Bytes for the host: sent while the unit talks, else held (about 100).
  void Say(const std::string& bytes, std::string* out);

  FirmwareConfig config_;
  SimPanTiltUnit unit_;
  std::string pending_;
  bool echo_ = true, verbose_ = true, slaved_ = false;
  // Atomic: read by tests (limit_mode(), hold_power()) while the firmware serves.
  std::atomic<drivers::LimitMode> limit_mode_;
  drivers::StepLimits user_limits_;
  bool continuous_pan_;
  std::atomic<drivers::HoldPower> hold_[2];
  long speed_[2], accel_[2];
  bool watch_limit_[2] = {false, false};
  drivers::StepLimits limits_;
  std::optional<drivers::Steps> queued_;  // slaved mode: the target A starts (counter)
  // The counter is the unit's true steps less offset_: 0 after a reset, the
  // axes' position at power-up in RD, where homed_ is false until R.
  drivers::Steps offset_;
  bool homed_ = true;
  bool reset_on_power_up_;
  std::string events_;  // limit events due, sent in front of the next reply
  int selected_ = 0;    // the network id the host selected
  std::string held_;    // output held while not selected
  int commands_ = 0, moves_ = 0;
};

// The firmware served by a thread: on a pseudo-terminal, where device() is
// a stable symlink to the pty's slave (so that a hang-up and replug keep the
// path), or, as an Ethernet unit, on a TCP port of 127.0.0.1, where device()
// is "tcp:127.0.0.1:PORT" and one host at a time is served.
class ServedPtu {
 public:
  static Result<std::unique_ptr<ServedPtu>> Start(FirmwareConfig config, std::string link_path);
  // On 127.0.0.1:`port` (0: a free one, which device() names).
  static Result<std::unique_ptr<ServedPtu>> StartTcp(FirmwareConfig config, int port);
  ~ServedPtu();
  ServedPtu(const ServedPtu&) = delete;
  ServedPtu& operator=(const ServedPtu&) = delete;

  [[nodiscard]] const std::string& device() const { return link_; }
  // The cable is pulled: the master closes and the link goes (TCP: the
  // connection and the listener close).
  void HangUp();
  // Plugged back in: a new pty, the link points to it. The unit keeps its state.
  Status Replug();
  // The next thing the unit says comes this much later (a slow reply).
  void DelayNextReply(int ms) { delay_next_ms_ = ms; }
  // The unit loses power for `off_ms` while the line stays up, then powers
  // up (PtuFirmware::PowerUp). Returns at once.
  void PowerCycle(int off_ms) { power_cycle_ms_ = off_ms; }
  PtuFirmware& firmware() { return firmware_; }

 private:
  ServedPtu(FirmwareConfig config, std::string link_path);
  Status Open();        // a pty, the link to it, and the thread that serves it
  Status OpenPty();     // a pty and the link to it
  Status OpenListen();  // TCP: the listening socket on port_
  // TCP: takes a host's connection when there is none; false while none.
  bool Accept();
  void Write(const std::string& out);
  // What the unit says, through the reply faults (delay, drop, garble);
  // false when it was dropped.
  bool SendWithFaults(std::string out);
  // faults.hang_up_after: the line drops, and comes back after
  // replug_after_ms; false when it stays gone (or the thread stops).
  bool HangUpIfDue();
  void Serve();
  void StopThread();

  PtuFirmware firmware_;
  FirmwareFaults faults_;
  int power_up_ms_ = 0;
  std::string link_;
  int master_ = -1;  // the pty's master, or the TCP connection (-1: none)
  bool tcp_ = false;
  int listen_ = -1;  // TCP: the listening socket
  int port_ = 0;     // TCP
  std::atomic<bool> stop_{false};
  std::atomic<int> delay_next_ms_{0};
  std::atomic<int> power_cycle_ms_{0};
  std::thread thread_;
  int replies_ = 0;
};

}  // namespace pthead::sim
