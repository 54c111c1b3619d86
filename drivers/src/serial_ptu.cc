#include "pthead/drivers/serial_ptu.h"

#include <poll.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <thread>

#include "pthead/drivers/ptu_reply.h"
#include "ptu_line.h"

namespace pthead::drivers {
namespace {

using Clock = std::chrono::steady_clock;

int MsLeft(Clock::time_point deadline) {
  return static_cast<int>(
      std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count());
}

// The reply to ED: "*" with echo already off, "ED *" while echo was on
// (the unit echoes the command, then answers on the same line).
bool IsEchoOffReply(const std::string& line) {
  return line == "*" || (line.size() >= 4 && line.compare(line.size() - 4, 4, "ED *") == 0);
}

// The commands that set both axes' speed and acceleration.
std::array<std::pair<std::string, long>, 4> SpeedCommands(const AxisSpeed& pan,
                                                          const AxisSpeed& tilt) {
  return {{{"PS", pan.steps_per_s},
           {"TS", tilt.steps_per_s},
           {"PA", pan.steps_per_s2},
           {"TA", tilt.steps_per_s2}}};
}

std::string Where(const Steps& s) {
  return "pan " + std::to_string(s.pan) + ", tilt " + std::to_string(s.tilt);
}

}  // namespace

SerialPtu::SerialPtu(SerialPtuConfig config) : config_(std::move(config)) {}

SerialPtu::~SerialPtu() {
  std::lock_guard lock(mu_);
  if (line_) {
    (void)SerialPtu::Halt();  // best effort
    Abandon();
  }
}

std::string SerialPtu::Describe() const {
  std::lock_guard lock(line_mu_);
  std::string notes = version_;
  if (limit_mode_ == LimitMode::kUser)
    notes += std::string(notes.empty() ? "" : "; ") + "user limits";
  if (continuous_pan_) notes += std::string(notes.empty() ? "" : "; ") + "continuous pan";
  return "serial PTU on " + config_.device + (notes.empty() ? "" : " (" + notes + ")");
}

StepSize SerialPtu::Resolution() const {
  std::lock_guard lock(line_mu_);
  return step_;
}

StepLimits SerialPtu::Limits() const {
  std::lock_guard lock(line_mu_);
  return limits_;
}

bool SerialPtu::LineDropped() const { return line_->Dropped(); }

void SerialPtu::Abandon() {
  std::lock_guard line(line_mu_);
  halt_replies_owed_ = 0;
  suspect_ = false;
  line_.reset();
}

Error SerialPtu::Gone(const std::string& command, const std::string& why) {
  Abandon();
  return Error{ErrorCode::kDeviceGone, "the PTU at " + config_.device + " hung up during " +
                                           command + " (" + why +
                                           "); it is reopened on the next command"};
}

Result<int> SerialPtu::Send(const std::string& bytes) {
  std::lock_guard line(line_mu_);
  if (!line_)
    return MakeError(ErrorCode::kDeviceGone, "the PTU at " + config_.device + " is closed");
  const int owed = halt_replies_owed_;
  halt_replies_owed_ = 0;  // the reader of this command's reply passes over them
  if (Status s = line_->Write(bytes); !s) return s.error();
  return owed;
}

bool SerialPtu::Unasked(std::string* line, int* halts_before, bool homing) {
  std::string axes;
  *line = TakeLimitEvents(*line, &axes);
  if (!axes.empty() && !homing && fault_.empty()) {
    // With limits enforced a limit is only reached when the unit lost
    // synchrony (manual 4.3.5): its steps no longer mean the angles. (A
    // reset's own "!T!T!P!P" are its homing, no fault.)
    const std::string axis = axes.front() == 'P' ? "pan" : "tilt";
    fault_ = "the PTU lost synchrony on the " + axis + " axis (it reported !" + axes.front() +
             ": a limit hit with limits enforced); home the head (reset) before moving it again";
  }
  if (IsPowerUpBanner(*line)) {
    if (!handshaking_) {  // the handshake is what follows a banner
      power_cycled_ = true;
      power_up_line_ = *line;
    }
    return true;
  }
  if (line->empty()) return true;  // events alone, or a blank line
  if (*line == "*" && halts_before != nullptr && *halts_before > 0) {
    --*halts_before;  // a halt's reply, written before the command awaited
    return true;
  }
  return false;
}

void SerialPtu::Drain(int quiet_ms) {
  if (!line_) return;
  int owed = 0;
  {
    std::lock_guard line(line_mu_);
    owed = halt_replies_owed_;
    halt_replies_owed_ = 0;
  }
  for (;;) {
    pollfd p{line_->fd(), POLLIN, 0};
    if (::poll(&p, 1, quiet_ms) <= 0 || (p.revents & POLLIN) == 0) break;
    if ((p.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0) break;  // gone: the command finds out
    auto read = line_->ReadLine(50);
    if (!read && read.error().code == ErrorCode::kDeviceGone) break;  // the command finds out
    if (!read) continue;  // part of a line: dropped with the rest (serial) or kept (TCP)
    std::string text = TrimPtu(*read);
    (void)Unasked(&text, &owed, false);
  }
  suspect_ = false;
  std::lock_guard line(line_mu_);
  halt_replies_owed_ += owed;  // replies still on their way
}

Status SerialPtu::Faulted() const {
  if (fault_.empty()) return {};
  return MakeError(ErrorCode::kMotorFault, fault_);
}

Status SerialPtu::Connect() {
  if (line_) return {};
  auto opened = PtuLine::Open(config_.device, config_.baud, config_.reply_timeout_ms);
  if (!opened) return opened.error();
  {
    std::lock_guard line(line_mu_);
    line_ = std::move(*opened);
    halt_replies_owed_ = 0;
  }
  if (Status s = Handshake(); !s) {
    if (line_) Abandon();
    return s;
  }
  return ReadUnit();
}

Status SerialPtu::Handshake() {
  handshaking_ = true;
  Status done = Greet();
  handshaking_ = false;
  return done;
}

Status SerialPtu::Greet() {
  // A lone delimiter ends whatever a previous host left half-sent, and
  // a networked unit answers only once its id is selected (manual 7.3.2).
  std::string start = " ";
  if (config_.unit_id != 0) start += "_" + std::to_string(config_.unit_id) + " ";
  if (auto sent = Send(start); !sent) return Gone("opening", sent.error().message);
  Drain(100);
  // Echo off (ED) first: until then every command comes back echoed. A
  // power-up banner ("Initializing...*") is not the reply: ED is sent again.
  bool heard = false;
  for (int attempt = 0;; ++attempt) {
    auto sent = Send("ED ");
    if (!sent) return Gone("ED", sent.error().message);
    const auto deadline = Clock::now() + std::chrono::milliseconds(config_.reply_timeout_ms);
    bool answered = false, banner = false;
    while (!answered && !banner && MsLeft(deadline) > 0) {
      auto read = line_->ReadLine(std::max(1, MsLeft(deadline)));
      if (!read && read.error().code == ErrorCode::kTimeout) break;
      if (!read) return Gone("ED", read.error().message);
      heard = true;
      const std::string line = TrimPtu(*read);
      if (IsEchoOffReply(line)) {
        answered = true;
      } else if (!line.empty() && line.front() != '!' && line.front() != '*') {
        banner = true;  // a banner or an echo without its reply: the unit was not ready
      }
    }
    if (answered) break;
    if (attempt >= 3 || (!heard && attempt >= 1)) {
      if (!heard) return Silent("ED (echo off)");
      return MakeError(ErrorCode::kParse, "the PTU at " + config_.device +
                                              " never answered ED (echo off) with '*': check "
                                              "that it is a FLIR / Directed Perception PTU");
    }
    Drain(100);
  }
  // Terse and unechoed, confirmed by a query that must answer "* <number>".
  if (auto r = Command("FT", config_.reply_timeout_ms); !r) return r.error();
  auto confirm = Command("PP", config_.reply_timeout_ms);
  if (!confirm) return confirm.error();
  if (auto v = ParsePtuNumber("PP", *confirm); !v) {
    return MakeError(ErrorCode::kParse, "the PTU at " + config_.device +
                                            " still echoes or answers verbosely after " +
                                            "ED and FT (it answered '" + *confirm + "' to PP)");
  }
  // Immediate execution (a unit left slaved queues moves until A), independent
  // control, and a halt of whatever a previous host started.
  for (const char* setup : {"I", "CI", "H"}) {
    if (auto r = Command(setup, config_.reply_timeout_ms); !r) return r.error();
  }
  if (Status s = EnforceLimits(); !s) return s;
  return SetHoldPower();
}

Status SerialPtu::SetHoldPower() {
  // With hold power off a stepper at rest falls to a full-step detent (some
  // 0.05 degree on a D46-17): a bias at every view. A unit that knows no
  // PH (older firmware) is left as it is.
  for (const char axis : {'P', 'T'}) {
    const std::string query = std::string(1, axis) + "H";
    auto answer = Command(query, config_.reply_timeout_ms);
    if (!answer && answer.error().code == ErrorCode::kInvalidArgument) continue;
    if (!answer) return answer.error();
    const std::optional<HoldPower> now = ParseHoldPower(*answer);
    if (!now) {
      return MakeError(ErrorCode::kParse, "the PTU at " + config_.device + " answered '" + *answer +
                                              "' to " + query +
                                              " (hold power): expected REGULAR, LOW or OFF");
    }
    const char* name = axis == 'P' ? "pan" : "tilt";
    if (config_.hold_power == HoldSetting::kKeep) {
      if (*now == HoldPower::kOff) {
        return MakeError(ErrorCode::kInvalidArgument,
                         std::string("the PTU's ") + name + " axis has its hold power off (" +
                             query +
                             " answered OFF): at rest it falls to a full-step detent, a bias "
                             "at every view; set pan_tilt.hold_power to \"regular\" or \"low\"");
      }
      continue;
    }
    const bool low = config_.hold_power == HoldSetting::kLow;
    if (*now == (low ? HoldPower::kLow : HoldPower::kRegular)) continue;
    if (auto r = Command(query + (low ? "L" : "R"), config_.reply_timeout_ms); !r) {
      return r.error();
    }
  }
  return {};
}

Status SerialPtu::EnforceLimits() {
  // A site's user limits (LU) keep a camera off its mount and cables: kept,
  // never widened to the factory's. Limits left disabled are enforced (LE).
  // A unit that knows no L (older firmware) is given LE, as before.
  auto mode = Command("L", config_.reply_timeout_ms);
  std::optional<LimitMode> m = mode ? ParseLimitMode(*mode) : std::nullopt;
  if (!mode && mode.error().code != ErrorCode::kInvalidArgument) return mode.error();
  if (mode && !m) {
    return MakeError(ErrorCode::kParse, "the PTU at " + config_.device + " answered '" + *mode +
                                            "' to L (limit mode): expected ENABLED, user or "
                                            "DISABLED");
  }
  if (m == LimitMode::kUser) {
    limit_mode_ = LimitMode::kUser;
    return {};
  }
  if (auto r = Command("LE", config_.reply_timeout_ms); !r) return r.error();
  limit_mode_ = LimitMode::kFactory;
  return {};
}

Error SerialPtu::Silent(const std::string& what) {
  const Error silent{ErrorCode::kTimeout, "the PTU at " + config_.device + " did not answer " +
                                              what + " within " +
                                              std::to_string(config_.reply_timeout_ms) +
                                              " ms: check the cable and the baud rate (" +
                                              std::to_string(config_.baud) + ")"};
  if (config_.unit_id != 0) return silent;
  // Only the selected unit answers, so each id is asked its own id (U).
  std::string probe;
  for (int id = 1; id <= 127; ++id) probe += "_" + std::to_string(id) + " U ";
  probe += "_0 ";
  if (!Send(probe)) return silent;
  const int bytes_ms =
      static_cast<int>(probe.size() * 10 * 1000 / static_cast<size_t>(config_.baud));
  const auto deadline =
      Clock::now() + std::chrono::milliseconds(bytes_ms + config_.reply_timeout_ms);
  while (MsLeft(deadline) > 0) {
    auto read = line_->ReadLine(std::max(1, MsLeft(deadline)));
    if (!read) break;
    const std::string line = TrimPtu(*read);
    const size_t digits = line.find_last_not_of("0123456789");
    if (line.empty() || line.front() != '*' || digits == line.size() - 1) continue;
    const std::string id = line.substr(digits + 1);
    if (id == "0") {  // a lone unit after all, and a slow one
      return Error{ErrorCode::kTimeout,
                   silent.message.substr(0, silent.message.find(": check")) +
                       ", but answered later: raise pan_tilt.reply_timeout_ms"};
    }
    return Error{ErrorCode::kNotFound, "the PTU at " + config_.device +
                                           " answers only as network unit " + id +
                                           " (manual 7.3): set pan_tilt.unit_id to " + id +
                                           ", or make it a lone unit with U0 then DS"};
  }
  return silent;
}

Status SerialPtu::ReadUnit() {
  StepSize step;
  for (auto [command, out] : {std::pair{"PR", &step.pan_deg}, std::pair{"TR", &step.tilt_deg}}) {
    auto resolution = Command(command, config_.reply_timeout_ms);
    if (!resolution) return resolution.error();
    try {
      *out = std::stod(*resolution) / 3600.0;  // arc-seconds a position
    } catch (const std::exception&) {
      *out = 0;
    }
    if (!(*out > 0)) {
      return MakeError(ErrorCode::kParse, std::string("the PTU answered '") + *resolution +
                                              "' to " + command +
                                              " (resolution): expected arc-seconds");
    }
  }
  auto limits = ReadLimits(step);
  if (!limits) return limits.error();
  if (Status s = ReadSpeedLimits(); !s) return s;
  if (auto speeds = ReadSpeeds(); !speeds) return speeds.error();
  auto version = Command("V", config_.reply_timeout_ms);
  std::lock_guard line(line_mu_);
  step_ = step;
  limits_ = *limits;
  if (version) version_ = version->substr(0, version->find(','));
  return {};
}

Result<StepLimits> SerialPtu::ReadLimits(const StepSize& step) {
  // PN PX TN TX give the limits in force; under user limits, PNU PXU TNU
  // TXU are read too and the narrower of each pair kept.
  StepLimits limits;
  long* out[] = {&limits.pan_min, &limits.pan_max, &limits.tilt_min, &limits.tilt_max};
  const char* queries[] = {"PN", "PX", "TN", "TX"};
  const char* user[] = {"PNU", "PXU", "TNU", "TXU"};
  for (int i = 0; i < 4; ++i) {
    auto v = Query(queries[i]);
    if (!v) return v.error();
    *out[i] = *v;
    if (limit_mode_ != LimitMode::kUser) continue;
    auto u = Query(user[i]);
    if (!u) return u.error().With("reading the user limits");
    *out[i] = i % 2 == 0 ? std::max(*out[i], *u) : std::min(*out[i], *u);
  }
  // Continuous pan (PCE): the pan axis has no limits; its reach is taken as
  // one turn, -180 to +180 degrees. A unit that knows no PC has none.
  continuous_pan_ = false;
  if (auto pc = Command("PC", config_.reply_timeout_ms); pc) {
    continuous_pan_ = IsEnabled(*pc);
  } else if (pc.error().code != ErrorCode::kInvalidArgument) {
    return pc.error();
  }
  if (continuous_pan_) {
    const long turn = std::lround(180.0 / step.pan_deg);
    limits.pan_min = -turn;
    limits.pan_max = turn;
  }
  return limits;
}

Result<std::string> SerialPtu::ReadReply(const std::string& command, int timeout_ms,
                                         int halts_before) {
  const auto deadline = Clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    auto read = line_->ReadLine(std::max(1, MsLeft(deadline)));
    if (!read && read.error().code == ErrorCode::kTimeout) {
      suspect_ = true;  // the reply may still come: it must not pass for the next one's
      (void)Halt();     // best effort: its reply is passed over later
      return MakeError(ErrorCode::kTimeout, "the PTU did not answer " + command + " within " +
                                                std::to_string(timeout_ms) + " ms");
    }
    if (!read) return Gone(command, read.error().message);
    std::string line = TrimPtu(*read);
    // An echo of the command ("PP * Current Pan position is 0"): echo is
    // on again, so the unit lost its settings with its power.
    if (!handshaking_ && line.size() > command.size() && line.rfind(command + " ", 0) == 0) {
      power_cycled_ = true;
      power_up_line_.clear();
    }
    const bool unasked = Unasked(&line, &halts_before, command == "R");
    if (power_cycled_) return PowerCycled(command);
    if (!unasked) return line;
  }
}

Result<std::string> SerialPtu::Command(const std::string& command, int timeout_ms) {
  if (auto st = Connect(); !st) return st.error();
  for (int attempt = 0;; ++attempt) {
    // What came unasked (a late reply, a halt's, a lost synchrony, a
    // banner) is read first; after a timeout, until the line has been
    // quiet for a reply's time.
    Drain(suspect_ ? config_.reply_timeout_ms : 0);
    if (power_cycled_) {
      if (Status s = Recover(); !s) return s.error();
    }
    auto halts_before = Send(command + " ");
    if (!halts_before) return Gone(command, halts_before.error().message);
    auto line = ReadReply(command, timeout_ms, *halts_before);
    // A power cycle in the middle: the command is sent once more to the
    // unit set up again (the reply it was owed never comes).
    if (!line && power_cycled_ && attempt == 0) continue;
    if (!line) return line.error();
    auto reply = ParsePtuReply(command, *line);
    if (!reply) (void)Halt();  // best effort: its reply is passed over later
    return reply;
  }
}

Result<long> SerialPtu::Query(const std::string& command) {
  auto r = Command(command, config_.reply_timeout_ms);
  if (!r) return r.error();
  if (IsVerboseAnswer(*r)) {
    // Verbose again without a banner seen (it came while nobody read):
    // the unit lost its settings, and maybe its position, with its power.
    power_cycled_ = true;
    power_up_line_.clear();
    r = Command(command, config_.reply_timeout_ms);
    if (!r) return r.error();
  }
  auto v = ParsePtuNumber(command, *r);
  if (!v) (void)Halt();  // best effort: its reply is passed over later
  return v;
}

Error SerialPtu::PowerCycled(const std::string& command) {
  return Error{ErrorCode::kMotorFault,
               "the PTU at " + config_.device + " powered up again during " + command};
}

Status SerialPtu::Recover() {
  power_cycled_ = false;
  ++power_cycles_;
  // The rest of the power-up: the unit is done once a line ends in '*'
  // ("Initializing...*"); the homing of reset mode RE shows as its limit
  // events, as R's reply does.
  std::string last = power_up_line_;
  bool homed = last.find("!T") != std::string::npos || last.find("!P") != std::string::npos;
  const auto deadline = Clock::now() + std::chrono::milliseconds(config_.reset_timeout_ms);
  while (!last.empty() && last.back() != '*' && MsLeft(deadline) > 0) {
    auto read = line_->ReadLine(std::max(1, MsLeft(deadline)));
    if (!read && read.error().code == ErrorCode::kTimeout) break;
    if (!read) return Gone("the power-up", read.error().message);
    last = TrimPtu(*read);
    homed = homed || last.find("!T") != std::string::npos || last.find("!P") != std::string::npos;
  }
  power_up_line_.clear();
  // Echo, verbose replies and the speeds are back at their power-up values:
  // the handshake again, the speeds this driver set, the unit read again.
  if (Status s = Handshake(); !s) return s;
  if (speeds_) {
    for (const auto& [op, value] : SpeedCommands(speeds_->first, speeds_->second)) {
      if (auto r = Command(op + std::to_string(value), config_.profile_timeout_ms); !r) {
        return r.error();
      }
    }
  }
  if (Status s = ReadUnit(); !s) return s;
  if (!homed && fault_.empty()) {
    // Reset mode RD: the counter restarted wherever the axes stood.
    fault_ = "the PTU at " + config_.device +
             " was power-cycled and did not home itself (reset mode RD): its steps no longer "
             "mean the angles; home the head (reset) before moving it again";
  }
  return {};
}

Status SerialPtu::Open() {
  std::lock_guard lock(mu_);
  return Connect();
}

Result<Steps> SerialPtu::Position() {
  std::lock_guard lock(mu_);
  for (;;) {
    const int cycles = power_cycles_;
    auto pan = Query("PP");
    if (!pan) return pan.error();
    auto tilt = Query("TP");
    if (!tilt) return tilt.error();
    if (Status s = Faulted(); !s) return s.error();
    // A power-up between the two: the pan was read before it; read again.
    if (power_cycles_ == cycles) return Steps{*pan, *tilt};
  }
}

Status SerialPtu::MoveTo(const Steps& target) {
  std::lock_guard lock(mu_);
  if (auto st = Connect(); !st) return st;
  // A lost synchrony reported since the last command fails the move; after
  // a timeout, the line is drained until quiet, as Command would.
  Drain(suspect_ ? config_.reply_timeout_ms : 0);
  if (Status s = Faulted(); !s) return s;
  halts_at_move_ = halts_.load();
  target_ = target;
  for (const auto& [cmd, value] : {std::pair{"PP", target.pan}, std::pair{"TP", target.tilt}}) {
    if (auto r = Command(cmd + std::to_string(value), config_.reply_timeout_ms); !r) {
      return r.error();
    }
  }
  return {};
}

std::chrono::milliseconds SerialPtu::StallAfter() const {
  // An axis is stalled once it has not moved for four times as long as its
  // first step from rest takes: a ramp to one step, then a step at speed
  // (a slow axis takes seconds a step); never less than 0.3 s.
  double worst_s = 0;
  for (const AxisSpeed& a : {profile_.pan, profile_.tilt}) {
    if (a.steps_per_s <= 0) continue;
    const double ramp =
        a.steps_per_s2 > 0 ? std::sqrt(2.0 / static_cast<double>(a.steps_per_s2)) : 0;
    worst_s = std::max(worst_s, ramp + 1.0 / static_cast<double>(a.steps_per_s));
  }
  return std::chrono::milliseconds(std::max<long>(300, std::lround(4000 * worst_s)));
}

Status SerialPtu::AwaitStopped(std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  Steps last{};
  auto moved_at = Clock::now();
  for (bool first = true;; first = false) {
    auto now = Position();
    if (!now) return now.error();
    Steps target;
    bool halted = false;
    std::chrono::milliseconds stall_after{};
    {
      std::lock_guard lock(mu_);
      target = target_;
      halted = halts_.load() != halts_at_move_;
      stall_after = StallAfter();
    }
    if (*now == target) return {};
    if (first || *now != last) moved_at = Clock::now();
    if (Clock::now() - moved_at >= stall_after) {
      if (halted) return {};  // where a halt left it
      return MakeError(ErrorCode::kMotorFault,
                       "the PTU stopped short of its target: at " + Where(*now) +
                           " steps, asked for " + Where(target) +
                           " (a stall, or a unit that did not execute the move); home it");
    }
    last = *now;
    if (Clock::now() >= deadline) {
      (void)Halt();  // best effort
      return MakeError(ErrorCode::kTimeout, "the PTU was still moving after " +
                                                std::to_string(timeout.count()) + " ms (at " +
                                                Where(*now) + "); it was halted");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

Status SerialPtu::Halt() {
  // Never waits for mu_: a reset or a slow command may hold it for seconds.
  ++halts_;
  std::lock_guard line(line_mu_);
  if (!line_) {
    return MakeError(ErrorCode::kDeviceGone,
                     "the PTU at " + config_.device + " is not connected: nothing to halt");
  }
  if (Status sent = line_->Write("H "); !sent) {
    return MakeError(ErrorCode::kDeviceGone, "cannot send H (halt) to the PTU at " +
                                                 config_.device + ": " + sent.error().message);
  }
  ++halt_replies_owed_;
  return {};
}

Status SerialPtu::SetSpeeds(const AxisSpeed& pan, const AxisSpeed& tilt) {
  std::lock_guard lock(mu_);
  // A profile change takes the unit long enough that it must not overlap a
  // move: two readings of the position must agree.
  Steps seen[2];
  for (Steps& s : seen) {
    auto p = Query("PP");
    if (!p) return p.error();
    auto t = Query("TP");
    if (!t) return t.error();
    s = {*p, *t};
    if (&s == &seen[0]) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  if (seen[0] != seen[1]) {
    return MakeError(ErrorCode::kBusy, "the PTU is moving (from " + Where(seen[0]) + " to " +
                                           Where(seen[1]) +
                                           " steps): speeds and accelerations change only at rest");
  }
  if (Status s = CheckSpeed("pan", "PL, PU", pan.steps_per_s); !s) return s;
  if (Status s = CheckSpeed("tilt", "TL, TU", tilt.steps_per_s); !s) return s;
  for (const auto& [op, value] : SpeedCommands(pan, tilt)) {
    auto r = Command(op + std::to_string(value), config_.profile_timeout_ms);
    if (!r) return r.error();
  }
  speeds_ = {pan, tilt};  // set again after a power cycle
  profile_ = {pan, tilt};
  return {};
}

Result<PanTiltSpeeds> SerialPtu::Speeds() {
  std::lock_guard lock(mu_);
  return ReadSpeeds();
}

Result<PanTiltSpeeds> SerialPtu::ReadSpeeds() {
  // PS, TS, PA and TA without an argument query the target speed and the
  // acceleration (positions/sec, positions/sec^2).
  long v[4] = {};
  const char* ops[4] = {"PS", "TS", "PA", "TA"};
  for (int i = 0; i < 4; ++i) {
    auto r = Query(ops[i]);
    if (!r) return r.error().With("reading the speeds");
    v[i] = *r;
  }
  profile_ = PanTiltSpeeds{{v[0], v[2]}, {v[1], v[3]}};
  return profile_;
}

Status SerialPtu::ReadSpeedLimits() {
  // PL..PU and TL..TU: the speeds each axis takes. A unit that knows no PL
  // (older firmware) is left to refuse a speed itself.
  const char* ops[4] = {"PL", "PU", "TL", "TU"};
  long v[4] = {};
  for (int i = 0; i < 4; ++i) {
    auto r = Command(ops[i], config_.reply_timeout_ms);
    if (!r && r.error().code == ErrorCode::kInvalidArgument) {
      speed_limits_.reset();
      return {};
    }
    if (!r) return r.error();
    auto n = ParsePtuNumber(ops[i], *r);
    if (!n) return n.error();
    v[i] = *n;
  }
  speed_limits_ = {{{v[0], v[1]}, {v[2], v[3]}}};
  return {};
}

Status SerialPtu::CheckSpeed(const char* axis, const char* ops, long speed) const {
  if (!speed_limits_) return {};
  const auto& [lo, hi] = (*speed_limits_)[axis[0] == 'p' ? 0 : 1];
  if (speed >= lo && speed <= hi) return {};
  return MakeError(ErrorCode::kInvalidArgument,
                   std::string("the PTU's ") + axis + " axis takes speeds from " +
                       std::to_string(lo) + " to " + std::to_string(hi) + " positions/sec (" + ops +
                       "), not " + std::to_string(speed) + "; choose a speed within them");
}

Status SerialPtu::Home() {
  std::lock_guard lock(mu_);
  if (auto st = Connect(); !st) return st;
  // A stale "*" waiting on the line must not end the wait for the reset.
  Drain(suspect_ ? config_.reply_timeout_ms : 20);
  auto halts_before = Send("R ");
  if (!halts_before) return Gone("R", halts_before.error().message);
  auto line = ReadReply("R", config_.reset_timeout_ms, *halts_before);
  if (!line) {
    if (line.error().code == ErrorCode::kTimeout) {
      return MakeError(ErrorCode::kTimeout, "the PTU did not finish R (reset and home) within " +
                                                std::to_string(config_.reset_timeout_ms) + " ms");
    }
    return line.error();
  }
  if (line->empty() || line->back() != '*') {
    return MakeError(ErrorCode::kParse,
                     "the PTU answered '" + *line + "' to R: expected !T!T!P!P* when homed");
  }
  fault_.clear();
  target_ = {0, 0};
  halts_at_move_ = halts_.load();
  // The limits are found at the reset (manual 4.3.4): read them again.
  return ReadUnit();
}

}  // namespace pthead::drivers
