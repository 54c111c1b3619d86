#include "pthead/drivers/serial_ptu.h"

#include "pthead/drivers/ptu_reply.h"

#include <poll.h>
#include <pty.h>
#include <unistd.h>

#include <libserial/SerialPort.h>
#include <cmath>
#include <thread>

namespace pthead::drivers {
namespace {

Result<LibSerial::BaudRate> Baud(int baud) {
  switch (baud) {
    case 9600:
      return LibSerial::BaudRate::BAUD_9600;
    case 19200:
      return LibSerial::BaudRate::BAUD_19200;
    case 38400:
      return LibSerial::BaudRate::BAUD_38400;
    case 57600:
      return LibSerial::BaudRate::BAUD_57600;
    case 115200:
      return LibSerial::BaudRate::BAUD_115200;
    default:
      break;
  }
  return MakeError(ErrorCode::kInvalidArgument,
                   "baud " + std::to_string(baud) +
                       " is not one the PTU speaks (9600, 19200, 38400, 57600, 115200)");
}

}  // namespace

SerialPtu::SerialPtu(SerialPtuConfig config) : config_(std::move(config)) {}

SerialPtu::~SerialPtu() {
  std::lock_guard lock(mu_);
  if (port_) {
    HaltQuietly();
    Abandon();
  }
}

std::string SerialPtu::Describe() const {
  std::lock_guard lock(mu_);
  return "serial PTU on " + config_.device + (version_.empty() ? "" : " (" + version_ + ")");
}

double SerialPtu::StepDegrees() const {
  std::lock_guard lock(mu_);
  return step_deg_;
}

StepLimits SerialPtu::Limits() const {
  std::lock_guard lock(mu_);
  return limits_;
}

bool SerialPtu::LineDropped() const {
  pollfd p{port_->GetFileDescriptor(), POLLIN, 0};
  return ::poll(&p, 1, 0) > 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0;
}

void SerialPtu::Abandon() {
  if (!port_) return;
  // libserial 1.0's Close() throws when the line is gone (its tcsetattr
  // fails) and leaves the port open, and its noexcept destructor then calls
  // std::terminate. Put a live pseudo-terminal under the dead descriptor so
  // that Close() succeeds and releases everything.
  try {
    port_->Close();
  } catch (const std::exception&) {
    int master = -1, slave = -1;
    if (::openpty(&master, &slave, nullptr, nullptr, nullptr) == 0) {
      ::dup2(slave, port_->GetFileDescriptor());
      ::close(slave);
      try {
        port_->Close();
      } catch (const std::exception&) {
        // Closed as far as it goes; the descriptor is ours to drop below.
      }
      ::close(master);
    }
  }
  if (port_->IsOpen()) {
    (void)port_.release();  // cannot be destroyed safely: keep it, never terminate
  }
  port_.reset();
}

Status SerialPtu::Connect() {
  if (port_) return {};
  auto baud = Baud(config_.baud);
  if (!baud) return baud.error();
  auto port = std::make_unique<LibSerial::SerialPort>();
  try {
    port->Open(config_.device);
    port->SetBaudRate(*baud);
    port->SetCharacterSize(LibSerial::CharacterSize::CHAR_SIZE_8);
    port->SetParity(LibSerial::Parity::PARITY_NONE);
    port->SetStopBits(LibSerial::StopBits::STOP_BITS_1);
    port->SetFlowControl(LibSerial::FlowControl::FLOW_CONTROL_NONE);
    port->FlushIOBuffers();
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kDeviceGone,
                     "cannot open the PTU at " + config_.device + ": " + e.what() +
                         " (is it plugged in, and is this user in the dialout group?)");
  }
  port_ = std::move(port);
  // Echo off first: until then every command comes back echoed.
  try {
    port_->Write("ED ");
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::milliseconds(config_.reply_timeout_ms);
    for (;;) {
      std::string line;
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) throw LibSerial::ReadTimeout("no reply to ED");
      port_->ReadLine(line, '\n', static_cast<size_t>(left.count()));
      if (TrimPtu(line).find('*') != std::string::npos) break;
    }
  } catch (const LibSerial::ReadTimeout&) {
    Abandon();
    return MakeError(ErrorCode::kTimeout, "the PTU at " + config_.device +
                                              " did not answer ED (echo off) within " +
                                              std::to_string(config_.reply_timeout_ms) +
                                              " ms: check the cable and the baud rate");
  } catch (const std::exception& e) {
    Abandon();
    return MakeError(ErrorCode::kDeviceGone,
                     "the PTU at " + config_.device + " failed during ED: " + e.what());
  }
  for (const char* setup : {"FT", "CI", "LE"}) {
    if (auto r = Command(setup, config_.reply_timeout_ms); !r) return r.error();
  }
  auto resolution = Command("PR", config_.reply_timeout_ms);
  if (!resolution) return resolution.error();
  try {
    step_deg_ = std::stod(*resolution) / 3600.0;  // arc-seconds a position
  } catch (const std::exception&) {
    return MakeError(ErrorCode::kParse, "the PTU answered '" + *resolution +
                                            "' to PR (resolution): expected arc-seconds");
  }
  long* out[] = {&limits_.pan_min, &limits_.pan_max, &limits_.tilt_min, &limits_.tilt_max};
  const char* queries[] = {"PN", "PX", "TN", "TX"};
  for (int i = 0; i < 4; ++i) {
    auto v = Query(queries[i]);
    if (!v) return v.error();
    *out[i] = *v;
  }
  auto version = Command("V", config_.reply_timeout_ms);
  if (version) version_ = version->substr(0, version->find(','));
  return {};
}

Result<std::string> SerialPtu::Command(const std::string& command, int timeout_ms) {
  if (auto st = Connect(); !st) return st.error();
  std::string line;
  try {
    // A reply that came after its command timed out must not pass for this
    // command's: start from an empty input queue.
    port_->FlushInputBuffer();
    port_->Write(command + " ");
    for (;;) {
      port_->ReadLine(line, '\n', static_cast<size_t>(timeout_ms));
      line = TrimPtu(line);
      // Asynchronous limit hits arrive on their own lines.
      if (line == "!P" || line == "!T") continue;
      break;
    }
  } catch (const LibSerial::ReadTimeout&) {
    // libserial reads a line that dropped as a silent one: ask the line.
    if (LineDropped()) {
      Abandon();
      return MakeError(ErrorCode::kDeviceGone,
                       "the PTU at " + config_.device + " hung up during " + command +
                           " (the line dropped); it is reopened on the next command");
    }
    HaltQuietly();
    return MakeError(ErrorCode::kTimeout, "the PTU did not answer " + command + " within " +
                                              std::to_string(timeout_ms) + " ms");
  } catch (const std::exception& e) {
    Abandon();
    return MakeError(ErrorCode::kDeviceGone, "the PTU at " + config_.device + " hung up during " +
                                                 command + " (" + e.what() +
                                                 "); it is reopened on the next command");
  }
  auto reply = ParsePtuReply(command, line);
  if (!reply) HaltQuietly();
  return reply;
}

Result<long> SerialPtu::Query(const std::string& command) {
  auto r = Command(command, config_.reply_timeout_ms);
  if (!r) return r.error();
  auto v = ParsePtuNumber(command, *r);
  if (!v) HaltQuietly();
  return v;
}

void SerialPtu::HaltQuietly() {
  if (!port_) return;
  try {
    port_->Write("H ");
    std::string line;
    port_->ReadLine(line, '\n', 200);
  } catch (const std::exception&) {
    // Best effort: the reply may be lost or the line gone.
  }
}

Status SerialPtu::Open() {
  std::lock_guard lock(mu_);
  return Connect();
}

Result<Steps> SerialPtu::Position() {
  std::lock_guard lock(mu_);
  auto pan = Query("PP");
  if (!pan) return pan.error();
  auto tilt = Query("TP");
  if (!tilt) return tilt.error();
  return Steps{*pan, *tilt};
}

Status SerialPtu::MoveTo(const Steps& target) {
  std::lock_guard lock(mu_);
  for (const auto& [cmd, value] : {std::pair{"PP", target.pan}, std::pair{"TP", target.tilt}}) {
    if (auto r = Command(cmd + std::to_string(value), config_.reply_timeout_ms); !r) {
      return r.error();
    }
  }
  target_ = target;
  return {};
}

Status SerialPtu::AwaitStopped(std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  Steps last{};
  int unchanged = 0;
  for (bool first = true;; first = false) {
    auto now = Position();
    if (!now) return now.error();
    Steps target;
    {
      std::lock_guard lock(mu_);
      target = target_;
    }
    if (*now == target) return {};
    unchanged = !first && *now == last ? unchanged + 1 : 0;
    if (unchanged >= 5) return {};  // halted or stalled short of the target
    last = *now;
    if (std::chrono::steady_clock::now() >= deadline) {
      std::lock_guard lock(mu_);
      HaltQuietly();
      return MakeError(ErrorCode::kTimeout, "the PTU was still moving after " +
                                                std::to_string(timeout.count()) + " ms (at pan " +
                                                std::to_string(now->pan) + ", tilt " +
                                                std::to_string(now->tilt) + "); it was halted");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

Status SerialPtu::Halt() {
  std::lock_guard lock(mu_);
  auto r = Command("H", config_.reply_timeout_ms);
  if (!r) return r.error();
  return {};
}

Status SerialPtu::SetSpeeds(const AxisSpeed& pan, const AxisSpeed& tilt) {
  std::lock_guard lock(mu_);
  for (const auto& [op, value] :
       {std::pair{"PS", pan.steps_per_s}, std::pair{"TS", tilt.steps_per_s},
        std::pair{"PA", pan.steps_per_s2}, std::pair{"TA", tilt.steps_per_s2}}) {
    auto r = Command(op + std::to_string(value), config_.reply_timeout_ms);
    if (!r) return r.error();
  }
  return {};
}

Status SerialPtu::Home() {
  std::lock_guard lock(mu_);
  if (auto st = Connect(); !st) return st;
  std::string line;
  try {
    port_->Write("R ");
    port_->ReadLine(line, '\n', static_cast<size_t>(config_.reset_timeout_ms));
  } catch (const LibSerial::ReadTimeout&) {
    return MakeError(ErrorCode::kTimeout, "the PTU did not finish R (reset and home) within " +
                                              std::to_string(config_.reset_timeout_ms) + " ms");
  } catch (const std::exception& e) {
    Abandon();
    return MakeError(ErrorCode::kDeviceGone,
                     "the PTU at " + config_.device + " hung up during R (" + e.what() + ")");
  }
  line = TrimPtu(line);
  if (line.empty() || line.back() != '*') {
    return MakeError(ErrorCode::kParse,
                     "the PTU answered '" + line + "' to R: expected !T!T!P!P* when homed");
  }
  target_ = {0, 0};
  return {};
}

}  // namespace pthead::drivers
