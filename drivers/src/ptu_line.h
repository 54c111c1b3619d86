// The line a PTU speaks its ASCII protocol over: a serial port (libserial),
// or a TCP stream to an Ethernet unit (PTU-E46, D48E: the same protocol,
// port 4000 by default). The serial driver reads and writes through it.
#pragma once

#include <memory>
#include <string>

#include "pthead/result.h"

namespace pthead::drivers {

class PtuLine {
 public:
  virtual ~PtuLine() = default;
  // Opens `device`: "tcp:HOST:PORT" (PORT defaults to 4000), else a serial
  // device at `baud`. kDeviceGone, with what to check, when it cannot.
  static Result<std::unique_ptr<PtuLine>> Open(const std::string& device, int baud,
                                               int connect_timeout_ms);

  // The descriptor to poll for input.
  [[nodiscard]] virtual int fd() const = 0;
  // The next line (up to and without '\n'); kTimeout when none came within
  // `timeout_ms` (a part of a line stays for the next call, or is dropped on
  // serial), kDeviceGone when the line went.
  virtual Result<std::string> ReadLine(int timeout_ms) = 0;
  // Writes all of `bytes`; kDeviceGone when the line went. Never raises
  // SIGPIPE.
  virtual Status Write(const std::string& bytes) = 0;
  // The other end hung up (POLLHUP, POLLERR) or closed the stream.
  [[nodiscard]] virtual bool Dropped() const = 0;
};

}  // namespace pthead::drivers
