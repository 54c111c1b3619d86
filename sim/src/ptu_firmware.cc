#include "pthead/sim/ptu_firmware.h"

#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pty.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

namespace pthead::sim {
namespace {

constexpr const char* kCrLf = "\r\n";
constexpr const char* kVersion =
    "Pan-Tilt Controller v3.0.4 (pthead simulation), (C)2010-2014 FLIR Commercial Systems, "
    "Inc., All Rights Reserved";

// The unit's counter from its true steps, and back (PtuFirmware::offset_).
drivers::Steps Counter(const drivers::Steps& true_steps, const drivers::Steps& offset) {
  return {true_steps.pan - offset.pan, true_steps.tilt - offset.tilt};
}
drivers::Steps True(const drivers::Steps& counter, const drivers::Steps& offset) {
  return {counter.pan + offset.pan, counter.tilt + offset.tilt};
}

// The unit behind the firmware: with continuous pan its pan axis turns on
// without end (the hard limits are the tilt's alone).
SimPanTiltConfig UnitOf(const FirmwareConfig& config) {
  SimPanTiltConfig unit = config.unit;
  if (config.continuous_pan) {
    unit.limits.pan_min = -1'000'000'000;
    unit.limits.pan_max = 1'000'000'000;
  }
  return unit;
}

// The integer argument of a command: nullopt when there is none, an error
// when it does not parse (the firmware answers "! Illegal Command Argument").
Result<std::optional<long>> Argument(const std::string& arg) {
  if (arg.empty()) return std::optional<long>();
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(arg.c_str(), &end, 10);
  if (errno != 0 || end == arg.c_str() || *end != '\0') {
    return MakeError(ErrorCode::kParse, "not an integer: " + arg);
  }
  return std::optional<long>(v);
}

}  // namespace

PtuFirmware::PtuFirmware(FirmwareConfig config)
    : config_(config),
      unit_(UnitOf(config)),
      slaved_(config.start_slaved),
      limit_mode_(config.limit_mode),
      user_limits_(config.user_limits.value_or(config.unit.limits)),
      continuous_pan_(config.continuous_pan),
      hold_{config.hold_power, config.hold_power},
      limits_(config.unit.limits),
      reset_on_power_up_(config.reset_on_power_up) {
  // The simulated unit's Open only marks it open: it cannot fail.
  (void)unit_.Open();
  for (char c : config.faults.pending) {
    pending_ += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  }
  speed_[0] = std::lround(config.unit.pan.speed_steps_s);
  speed_[1] = std::lround(config.unit.tilt.speed_steps_s);
  accel_[0] = std::lround(config.unit.pan.accel_steps_s2);
  accel_[1] = std::lround(config.unit.tilt.accel_steps_s2);
}

bool PtuFirmware::Talks() const { return config_.unit_id == 0 || selected_ == config_.unit_id; }

bool PtuFirmware::Acts() const { return selected_ == 0 || Talks(); }

void PtuFirmware::Say(const std::string& bytes, std::string* out) {
  if (Talks()) {
    *out += bytes;
  } else if (held_.size() < 100) {  // manual 7.3.2: "about 100 bytes"
    held_ += bytes.substr(0, 100 - held_.size());
  }
}

std::string PtuFirmware::Receive(std::string_view bytes) {
  std::string out;
  for (char c : bytes) {
    if (echo_) Say(std::string(1, c), &out);
    if (c == ' ' || c == '\r' || c == '\n') {
      if (pending_.empty()) continue;
      std::string command;
      command.swap(pending_);
      if (command.front() == '_') {  // select a unit: no reply
        const auto id = Argument(command.substr(1));
        if (id && *id && **id >= 0 && **id <= 127) selected_ = static_cast<int>(**id);
        if (Talks()) {
          out += held_;
          held_.clear();
        }
      } else if (Acts()) {
        std::string reply = Execute(command);
        Say(events_ + reply, &out);  // limit events go out in front of a reply
        events_.clear();
      }
    } else if (pending_.size() < 64) {
      pending_ += static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    }
  }
  return out;
}

void PtuFirmware::Poll() {
  const bool settled = unit_.Now() >= unit_.MoveEndNs();
  if (settled) FallToDetents();
  for (int axis = 0; axis < 2; ++axis) {
    if (watch_limit_[axis] && settled) {
      events_ += axis == 0 ? "!P" : "!T";
      watch_limit_[axis] = false;
    }
  }
}

std::string PtuFirmware::Ok(const std::string& verbose, const std::string& terse) const {
  const std::string& text = verbose_ ? verbose : terse;
  return (text.empty() ? std::string("*") : "* " + text) + kCrLf;
}

std::string PtuFirmware::Position(char axis, bool absolute, const std::string& arg) {
  const bool pan = axis == 'P';
  const char* name = pan ? "Pan" : "Tilt";
  const auto parsed = Argument(arg);
  if (!parsed) return std::string("! Illegal Command Argument") + kCrLf;
  const std::optional<long> value = *parsed;
  if (!value) {
    const drivers::Steps now = Counter(*unit_.Position(), offset_);
    const long p = pan ? now.pan : now.tilt;
    return Ok(std::string("Current ") + name + " position is " + std::to_string(p),
              std::to_string(p));
  }
  // An axis that was not homed since the power came back in RD (the v3
  // firmware's answer, as reported).
  if (!homed_) return std::string("! Axis Error") + kCrLf;
  drivers::Steps target = queued_.value_or(Counter(unit_.Target(), offset_));
  long& t = pan ? target.pan : target.tilt;
  t = absolute ? *value : t + *value;
  const auto& l = limit_mode_ == drivers::LimitMode::kDisabled ? limits_ : InUse();
  const long lo = pan ? l.pan_min : l.tilt_min, hi = pan ? l.pan_max : l.tilt_max;
  if ((t > hi || t < lo) && !(pan && continuous_pan_)) {
    if (limit_mode_ != drivers::LimitMode::kDisabled) {
      return std::string("! ") + (t > hi ? "Maximum" : "Minimum") + " allowable " + name +
             " position is " + std::to_string(t > hi ? hi : lo) + kCrLf;
    }
    t = std::clamp(t, lo, hi);  // it runs into the hard limit, and says so
    watch_limit_[pan ? 0 : 1] = true;
  }
  if (++moves_ == config_.faults.lose_sync_at_move) {
    // Lost synchrony: the axis stops halfway and the unit reports a limit.
    const drivers::Steps now = Counter(*unit_.Position(), offset_);
    const long from = pan ? now.pan : now.tilt;
    t = from + (t - from) / 2;
    watch_limit_[pan ? 0 : 1] = true;
  }
  if (slaved_) {  // held until A (manual 4.3.7)
    queued_ = target;
    return Ok("", "");
  }
  if (auto st = unit_.MoveTo(True(target, offset_)); !st) {
    return "! " + st.error().message + kCrLf;
  }
  return Ok("", "");
}

std::string PtuFirmware::Execute(const std::string& command) {
  ++commands_;
  const std::string op = command.substr(0, std::min<size_t>(2, command.size()));
  const std::string arg = command.size() > 2 ? command.substr(2) : "";
  if (command == "FT") verbose_ = false;
  if (command == "FV") verbose_ = true;
  if (command == "ED") echo_ = false;
  if (command == "EE") echo_ = true;
  if (command == "I") slaved_ = false;
  if (command == "S") slaved_ = true;
  if (command == "RE") reset_on_power_up_ = true;  // manual 4.5.1: reset on power-up, or not
  if (command == "RD") reset_on_power_up_ = false;
  if (op == "PH" || op == "TH") return Hold(command);
  if (command == "L" || command == "LE" || command == "LU" || command == "LD" ||
      command.rfind("PNU", 0) == 0 || command.rfind("PXU", 0) == 0 ||
      command.rfind("TNU", 0) == 0 || command.rfind("TXU", 0) == 0 || command.rfind("PC", 0) == 0) {
    return Limits(command);
  }
  if (command == "FT" || command == "FV" || command == "ED" || command == "EE" || command == "CI" ||
      command == "I" || command == "S" || command == "RE" || command == "RD") {
    return Ok("", "");
  }
  if (command == "A") {
    if (queued_) {
      (void)unit_.MoveTo(True(*queued_, offset_));
      queued_.reset();
    }
    (void)unit_.AwaitStopped(std::chrono::milliseconds(600'000));
    return Ok("", "");
  }
  if (command == "H" || command == "HP" || command == "HT") {
    queued_.reset();
    (void)unit_.Halt();
    return Ok("", "");
  }
  if (command == "R") return Reset();
  if (command == "V") return Ok(kVersion, kVersion);
  if (command == "U") {
    return Ok("Unit ID is " + std::to_string(config_.unit_id), std::to_string(config_.unit_id));
  }
  if (command == "PR" || command == "TR" || command == "PN" || command == "PX" || command == "TN" ||
      command == "TX") {
    return Query(command);
  }
  if (op == "PP" || op == "TP") return Position(op[0], true, arg);
  if (op == "PO" || op == "TO") return Position(op[0], false, arg);
  if (op == "PS" || op == "TS" || op == "PA" || op == "TA") return Profile(op, arg);
  if (command == "PL" || command == "PU" || command == "TL" || command == "TU") {
    const bool upper = command[1] == 'U';
    const long v = upper ? config_.max_speed_steps_s : config_.min_speed_steps_s;
    return Ok(std::string(upper ? "Maximum " : "Minimum ") + (command[0] == 'P' ? "Pan" : "Tilt") +
                  " speed is " + std::to_string(v) + " positions/sec",
              std::to_string(v));
  }
  return std::string("! Illegal Command") + kCrLf;
}

std::string PtuFirmware::Query(const std::string& command) const {
  if (command == "PR" || command == "TR") {
    const drivers::StepSize& step = config_.unit.step;
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.4f",
                  (command == "PR" ? step.pan_deg : step.tilt_deg) * 3600.0);
    return Ok(
        std::string(buf) + " seconds arc per " + (command == "PR" ? "Pan" : "Tilt") + " position",
        buf);
  }
  const auto& l = InUse();  // PN PX TN TX report the limits in force
  const long v = command == "PN"   ? l.pan_min
                 : command == "PX" ? l.pan_max
                 : command == "TN" ? l.tilt_min
                                   : l.tilt_max;
  return Ok(std::string(command[1] == 'N' ? "Minimum " : "Maximum ") +
                (command[0] == 'P' ? "Pan" : "Tilt") + " position is " + std::to_string(v),
            std::to_string(v));
}

std::string PtuFirmware::Hold(const std::string& command) {
  using drivers::HoldPower;
  const int axis = command[0] == 'P' ? 0 : 1;
  if (command.size() == 2) {
    // The words are the ones asr_flir_ptu_driver looks for; the rest of the
    // verbose sentence is an assumption.
    const char* word = hold_[axis] == HoldPower::kRegular ? "REGULAR"
                       : hold_[axis] == HoldPower::kLow   ? "LOW"
                                                          : "OFF";
    return Ok(std::string(axis == 0 ? "Pan" : "Tilt") + " hold power mode is " + word, word);
  }
  const std::string set = command.substr(2);
  if (set == "R") hold_[axis] = HoldPower::kRegular;
  if (set == "L") hold_[axis] = HoldPower::kLow;
  if (set == "O") hold_[axis] = HoldPower::kOff;
  if (set != "R" && set != "L" && set != "O") return std::string("! Illegal Command") + kCrLf;
  return Ok("", "");
}

void PtuFirmware::FallToDetents() {
  const long d = config_.detent_steps;
  if (d <= 1) return;
  drivers::Steps now = *unit_.Position();
  drivers::Steps fallen = now;
  for (int axis = 0; axis < 2; ++axis) {
    if (hold_[axis] != drivers::HoldPower::kOff) continue;
    long& v = axis == 0 ? fallen.pan : fallen.tilt;
    v = static_cast<long>(std::lround(static_cast<double>(v) / static_cast<double>(d))) * d;
  }
  if (fallen == now) return;
  // The true angle moves; the counter does not know it.
  offset_.pan += fallen.pan - now.pan;
  offset_.tilt += fallen.tilt - now.tilt;
  (void)unit_.MoveTo(fallen);
}

const drivers::StepLimits& PtuFirmware::InUse() const {
  return limit_mode_ == drivers::LimitMode::kUser ? user_limits_ : limits_;
}

std::string PtuFirmware::Limits(const std::string& command) {
  using drivers::LimitMode;
  if (command == "LE") limit_mode_ = LimitMode::kFactory;
  if (command == "LU") limit_mode_ = LimitMode::kUser;
  if (command == "LD") limit_mode_ = LimitMode::kDisabled;
  if (command == "L") {
    // The verbose words are the manual's (4.3.5) for factory limits; the
    // user mode's wording and the terse form are assumptions.
    switch (limit_mode_) {
      case LimitMode::kFactory:
        return Ok("Limit bounds are ENABLED (soft limits enabled)", "ENABLED");
      case LimitMode::kUser:
        return Ok("Limit bounds are USER DEFINED (user limits enabled)", "USER");
      case LimitMode::kDisabled:
        return Ok("Limit bounds are DISABLED", "DISABLED");
    }
  }
  if (command.rfind("PC", 0) == 0) {
    if (command == "PCE") continuous_pan_ = true;
    if (command == "PCD") continuous_pan_ = false;
    if (command != "PC" && command != "PCE" && command != "PCD") {
      return std::string("! Illegal Command") + kCrLf;
    }
    if (command != "PC") return Ok("", "");
    const char* state = continuous_pan_ ? "ENABLED" : "DISABLED";
    return Ok(std::string("Continuous pan is ") + state, state);
  }
  if (command.size() >= 3 && command[2] == 'U') {  // PNU PXU TNU TXU
    long* slot = command[0] == 'P'
                     ? (command[1] == 'N' ? &user_limits_.pan_min : &user_limits_.pan_max)
                     : (command[1] == 'N' ? &user_limits_.tilt_min : &user_limits_.tilt_max);
    const auto parsed = Argument(command.substr(3));
    if (!parsed) return std::string("! Illegal Command Argument") + kCrLf;
    if (!*parsed) return Ok("User limit is " + std::to_string(*slot), std::to_string(*slot));
    *slot = **parsed;
    return Ok("", "");
  }
  return Ok("", "");
}

std::string PtuFirmware::Profile(const std::string& op, const std::string& arg) {
  const int axis = op[0] == 'P' ? 0 : 1;
  const bool speed = op[1] == 'S';
  long& slot = speed ? speed_[axis] : accel_[axis];
  const auto parsed = Argument(arg);
  if (!parsed || (*parsed && **parsed <= 0)) {
    return std::string("! Illegal Command Argument") + kCrLf;
  }
  const std::optional<long> value = *parsed;
  const char* name = axis == 0 ? "Pan" : "Tilt";
  if (!value) {
    return speed ? Ok(std::string("Target ") + name + " speed is " + std::to_string(slot) +
                          " positions/sec",
                      std::to_string(slot))
                 : Ok(std::string(name) + " acceleration is " + std::to_string(slot) +
                          " positions/sec^2",
                      std::to_string(slot));
  }
  if (speed && *value > config_.max_speed_steps_s) {  // the issue's report of a real unit's words
    return std::string("! ") + name + " speed cannot exceed " +
           std::to_string(config_.max_speed_steps_s) + " positions/sec" + kCrLf;
  }
  if (speed && *value < config_.min_speed_steps_s) {
    return std::string("! ") + name + " speed cannot be below " +
           std::to_string(config_.min_speed_steps_s) + " positions/sec" + kCrLf;
  }
  slot = *value;
  if (config_.profile_change_ms > 0) {  // the unit recomputes its ramp tables
    std::this_thread::sleep_for(std::chrono::milliseconds(config_.profile_change_ms));
  }
  unit_.SetProfiles({static_cast<double>(speed_[0]), static_cast<double>(accel_[0])},
                    {static_cast<double>(speed_[1]), static_cast<double>(accel_[1])});
  return Ok("", "");
}

void PtuFirmware::Home() {
  queued_.reset();
  (void)unit_.Home();
  std::this_thread::sleep_for(
      std::chrono::duration<double>(config_.reset_s / config_.unit.time_scale));
  offset_ = {};
  homed_ = true;
}

std::string PtuFirmware::PowerUp() {
  // What the unit loses with its power: the settings not saved as defaults
  // (manual 4.5.2) come back as saved, echo and verbose replies on.
  echo_ = verbose_ = true;
  limit_mode_ = config_.limit_mode;  // saved as a default, as the host left it
  hold_[0] = hold_[1] = config_.hold_power;
  slaved_ = false;
  queued_.reset();
  watch_limit_[0] = watch_limit_[1] = false;
  events_.clear();
  pending_.clear();
  held_.clear();
  selected_ = 0;
  speed_[0] = std::lround(config_.unit.pan.speed_steps_s);
  speed_[1] = std::lround(config_.unit.tilt.speed_steps_s);
  accel_[0] = std::lround(config_.unit.pan.accel_steps_s2);
  accel_[1] = std::lround(config_.unit.tilt.accel_steps_s2);
  unit_.SetProfiles({static_cast<double>(speed_[0]), static_cast<double>(accel_[0])},
                    {static_cast<double>(speed_[1]), static_cast<double>(accel_[1])});
  (void)unit_.Halt();  // the axes stop where the power left them
  std::string out = std::string("### ") + kVersion + kCrLf + "Initializing...";
  if (reset_on_power_up_) {
    Home();
    out += "!T!T!P!P";  // the homing's limit events, as R prints them
  } else {
    offset_ = *unit_.Position();  // the counter restarts where the axes stand
    homed_ = false;
  }
  return out + "*" + kCrLf;
}

std::string PtuFirmware::Reset() {
  Home();
  // The limits are found at the reset (manual 4.3.4).
  const long in = config_.faults.reset_narrows_steps;
  if (in > 0 && limits_.pan_max - limits_.pan_min > 4 * in &&
      limits_.tilt_max - limits_.tilt_min > 4 * in) {
    limits_ = {limits_.pan_min + in, limits_.pan_max - in, limits_.tilt_min + in,
               limits_.tilt_max - in};
  }
  return std::string("!T!T!P!P*") + kCrLf;
}

ServedPtu::ServedPtu(FirmwareConfig config, std::string link_path)
    : firmware_(config),
      faults_(config.faults),
      power_up_ms_(config.power_up_ms),
      link_(std::move(link_path)) {}

Result<std::unique_ptr<ServedPtu>> ServedPtu::Start(FirmwareConfig config, std::string link_path) {
  std::unique_ptr<ServedPtu> p(new ServedPtu(config, std::move(link_path)));
  if (auto st = p->Open(); !st) return st.error();
  return p;
}

Result<std::unique_ptr<ServedPtu>> ServedPtu::StartTcp(FirmwareConfig config, int port) {
  std::unique_ptr<ServedPtu> p(new ServedPtu(config, ""));
  p->tcp_ = true;
  p->port_ = port;
  if (auto st = p->Open(); !st) return st.error();
  return p;
}

Status ServedPtu::OpenListen() {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return MakeError(ErrorCode::kIo, std::string("socket: ") + std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);  // loopback only
  addr.sin_port = htons(static_cast<std::uint16_t>(port_));
  socklen_t len = sizeof addr;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 || ::listen(fd, 1) != 0 ||
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    return MakeError(ErrorCode::kIo,
                     "cannot listen on 127.0.0.1:" + std::to_string(port_) + ": " + why);
  }
  port_ = ntohs(addr.sin_port);
  link_ = "tcp:127.0.0.1:" + std::to_string(port_);
  listen_ = fd;
  return {};
}

bool ServedPtu::Accept() {
  if (master_ >= 0) return true;
  pollfd p{listen_, POLLIN, 0};
  if (::poll(&p, 1, 20) <= 0) return false;
  master_ = ::accept4(listen_, nullptr, nullptr, SOCK_CLOEXEC);
  if (master_ < 0) return false;
  const int one = 1;
  ::setsockopt(master_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  return true;
}

void ServedPtu::Write(const std::string& out) {
  size_t done = 0;
  while (done < out.size()) {
    const ssize_t n = tcp_ ? ::send(master_, out.data() + done, out.size() - done, MSG_NOSIGNAL)
                           : ::write(master_, out.data() + done, out.size() - done);
    if (n <= 0) break;
    done += static_cast<size_t>(n);
  }
}

Status ServedPtu::Open() {
  if (Status s = tcp_ ? OpenListen() : OpenPty(); !s) return s;
  stop_ = false;
  thread_ = std::thread([this] { Serve(); });
  return {};
}

Status ServedPtu::OpenPty() {
  int master = -1, slave = -1;
  char name[128] = {};
  if (::openpty(&master, &slave, name, nullptr, nullptr) != 0) {
    return MakeError(ErrorCode::kIo, std::string("openpty failed: ") + std::strerror(errno));
  }
  // Raw on the unit's side: no line discipline between host and firmware.
  termios t{};
  ::tcgetattr(slave, &t);
  ::cfmakeraw(&t);
  ::tcsetattr(slave, TCSANOW, &t);
  ::close(slave);
  ::fcntl(master, F_SETFD, FD_CLOEXEC);
  const std::string tmp = link_ + ".new";
  ::unlink(tmp.c_str());
  if (::symlink(name, tmp.c_str()) != 0 || ::rename(tmp.c_str(), link_.c_str()) != 0) {
    ::close(master);
    return MakeError(ErrorCode::kIo,
                     "cannot link " + link_ + " to " + name + ": " + std::strerror(errno));
  }
  master_ = master;
  return {};
}

void ServedPtu::Serve() {
  // Powering up (once, after Start): what the host sends is lost, then the
  // banner. Its wording is the one reported from a real unit's terminal.
  auto powered = std::chrono::steady_clock::now() + std::chrono::milliseconds(power_up_ms_);
  bool banner = power_up_ms_ > 0;
  power_up_ms_ = 0;
  bool cycled = false;  // the power came back after a loss (PowerCycle): PowerUp is due
  while (!stop_) {
    if (const int off = power_cycle_ms_.exchange(0); off > 0) {
      powered = std::chrono::steady_clock::now() + std::chrono::milliseconds(off);
      cycled = true;
    }
    if (tcp_ && !Accept()) continue;  // no host connected yet
    pollfd p{master_, POLLIN, 0};
    const int ready = ::poll(&p, 1, 20);
    const bool up = std::chrono::steady_clock::now() >= powered;
    if (up) firmware_.Poll();
    std::string out;
    if (up && banner) {
      out += "Initializing...*\r\n";
      banner = false;
    }
    if (up && cycled) {
      out += firmware_.PowerUp();
      cycled = false;
    }
    if (ready > 0 && (p.revents & POLLIN)) {
      char buf[256];
      const ssize_t n = ::read(master_, buf, sizeof buf);
      if (n > 0 && up) out += firmware_.Receive(std::string_view(buf, static_cast<size_t>(n)));
      if (n == 0 && tcp_) {  // the host closed its connection: wait for the next
        ::close(master_);
        master_ = -1;
        continue;
      }
    } else if (ready > 0) {
      // No host has the slave open (POLLHUP): wait for one.
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (out.empty()) continue;
    if (!SendWithFaults(std::move(out))) continue;  // dropped
    if (faults_.power_cycle_after > 0 && firmware_.commands() >= faults_.power_cycle_after) {
      faults_.power_cycle_after = 0;
      power_cycle_ms_ = std::max(1, faults_.power_off_ms);
    }
    if (!HangUpIfDue()) return;
  }
}

bool ServedPtu::SendWithFaults(std::string out) {
  ++replies_;
  if (const int once = delay_next_ms_.exchange(0); once > 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(once));
  }
  if (faults_.delay_ms > 0 && (faults_.delay_reply == 0 || replies_ == faults_.delay_reply))
    std::this_thread::sleep_for(std::chrono::milliseconds(faults_.delay_ms));
  if (faults_.drop_every > 0 && replies_ % faults_.drop_every == 0) return false;
  if (faults_.corrupt_every > 0 && replies_ % faults_.corrupt_every == 0) {
    for (char& c : out) {
      if (c != '\r' && c != '\n') c = static_cast<char>(c ^ 0x5a);
    }
  }
  Write(out);
  return true;
}

bool ServedPtu::HangUpIfDue() {
  if (faults_.hang_up_after <= 0 || firmware_.commands() < faults_.hang_up_after) return true;
  faults_.hang_up_after = 0;
  ::close(master_);  // the host sees the line drop mid-conversation
  master_ = -1;
  if (tcp_) {  // the unit is gone from the network: no more connections
    ::close(listen_);
    listen_ = -1;
  } else {
    ::unlink(link_.c_str());
  }
  if (faults_.replug_after_ms <= 0) return false;
  const auto back =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(faults_.replug_after_ms);
  while (!stop_ && std::chrono::steady_clock::now() < back) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return !stop_ && (tcp_ ? OpenListen() : OpenPty());
}

void ServedPtu::StopThread() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void ServedPtu::HangUp() {
  StopThread();
  if (master_ >= 0) ::close(master_);
  master_ = -1;
  if (tcp_) {
    if (listen_ >= 0) ::close(listen_);
    listen_ = -1;
  } else {
    ::unlink(link_.c_str());
  }
}

Status ServedPtu::Replug() {
  HangUp();
  return Open();
}

ServedPtu::~ServedPtu() { HangUp(); }

}  // namespace pthead::sim
