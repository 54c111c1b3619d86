#include "ptu_line.h"

#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <pty.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <libserial/SerialPort.h>
#include <cerrno>
#include <chrono>
#include <cstring>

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

bool HungUp(int fd) {
  pollfd p{fd, POLLIN, 0};
  return ::poll(&p, 1, 0) > 0 && (p.revents & (POLLHUP | POLLERR | POLLNVAL)) != 0;
}

Status WriteAll(int fd, const std::string& bytes, bool socket) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = socket ? ::send(fd, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL)
                             : ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      return MakeError(ErrorCode::kDeviceGone,
                       std::string("write failed: ") + std::strerror(errno));
    }
    done += static_cast<size_t>(n);
  }
  return {};
}

class SerialLine : public PtuLine {
 public:
  explicit SerialLine(std::unique_ptr<LibSerial::SerialPort> port) : port_(std::move(port)) {}
  ~SerialLine() override {
    // libserial 1.0's Close() throws when the line is gone (its tcsetattr
    // fails) and leaves the port open, and its noexcept destructor then
    // calls std::terminate. Put a live pseudo-terminal under the dead
    // descriptor so that Close() succeeds and releases everything.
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
          // Closed as far as it goes.
        }
        ::close(master);
      }
    }
    if (port_->IsOpen()) (void)port_.release();  // cannot be destroyed safely: never terminate
  }
  [[nodiscard]] int fd() const override { return port_->GetFileDescriptor(); }
  Result<std::string> ReadLine(int timeout_ms) override {
    std::string line;
    try {
      port_->ReadLine(line, '\n', static_cast<size_t>(std::max(1, timeout_ms)));
    } catch (const LibSerial::ReadTimeout&) {
      // libserial reads a line that dropped as a silent one: ask the line.
      if (Dropped()) return MakeError(ErrorCode::kDeviceGone, "the line dropped");
      return MakeError(ErrorCode::kTimeout, "no line");
    } catch (const std::exception& e) {
      return MakeError(ErrorCode::kDeviceGone, e.what());
    }
    return line;
  }
  Status Write(const std::string& bytes) override { return WriteAll(fd(), bytes, false); }
  [[nodiscard]] bool Dropped() const override { return HungUp(fd()); }

 private:
  std::unique_ptr<LibSerial::SerialPort> port_;
};

class TcpLine : public PtuLine {
 public:
  explicit TcpLine(int fd) : fd_(fd) {}
  ~TcpLine() override { ::close(fd_); }
  [[nodiscard]] int fd() const override { return fd_; }
  Result<std::string> ReadLine(int timeout_ms) override {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      if (const size_t nl = buffer_.find('\n'); nl != std::string::npos) {
        std::string line = buffer_.substr(0, nl + 1);
        buffer_.erase(0, nl + 1);
        return line;
      }
      if (closed_) return MakeError(ErrorCode::kDeviceGone, "the unit closed the connection");
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      pollfd p{fd_, POLLIN, 0};
      const int ready = ::poll(&p, 1, static_cast<int>(std::max<long>(0, left.count())));
      if (ready < 0 && errno == EINTR) continue;
      if (ready <= 0) return MakeError(ErrorCode::kTimeout, "no line");
      char chunk[512];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) {
        closed_ = true;
        if (n < 0) return MakeError(ErrorCode::kDeviceGone, std::strerror(errno));
        continue;  // what was buffered first, then the end
      }
      buffer_.append(chunk, static_cast<size_t>(n));
    }
  }
  Status Write(const std::string& bytes) override { return WriteAll(fd_, bytes, true); }
  [[nodiscard]] bool Dropped() const override {
    if (closed_ || HungUp(fd_)) return true;
    char c;
    return ::recv(fd_, &c, 1, MSG_PEEK | MSG_DONTWAIT) == 0;  // an orderly close
  }

 private:
  int fd_;
  std::string buffer_;
  bool closed_ = false;
};

Result<std::unique_ptr<PtuLine>> OpenTcp(const std::string& device, int connect_timeout_ms) {
  // tcp:HOST:PORT, tcp:HOST (port 4000), tcp:[v6]:PORT.
  std::string rest = device.substr(4), host = rest, port = "4000";
  if (!rest.empty() && rest.front() == '[') {
    const size_t close = rest.find(']');
    if (close == std::string::npos) {
      return MakeError(ErrorCode::kInvalidArgument, device + ": expected tcp:[ADDRESS]:PORT");
    }
    host = rest.substr(1, close - 1);
    if (close + 1 < rest.size() && rest[close + 1] == ':') port = rest.substr(close + 2);
  } else if (const size_t colon = rest.rfind(':'); colon != std::string::npos) {
    host = rest.substr(0, colon);
    port = rest.substr(colon + 1);
  }
  if (host.empty() || port.empty() || port.find_first_not_of("0123456789") != std::string::npos) {
    return MakeError(ErrorCode::kInvalidArgument,
                     device + ": expected tcp:HOST:PORT (an Ethernet PTU listens on 4000)");
  }
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  if (const int rc = ::getaddrinfo(host.c_str(), port.c_str(), &hints, &found); rc != 0) {
    return MakeError(ErrorCode::kDeviceGone,
                     "cannot find the PTU at " + device + ": " + ::gai_strerror(rc));
  }
  std::string why = "no address";
  for (addrinfo* a = found; a != nullptr; a = a->ai_next) {
    const int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (fd < 0) continue;
    int err = ::connect(fd, a->ai_addr, a->ai_addrlen) == 0 ? 0 : errno;
    if (err == EINPROGRESS) {
      pollfd p{fd, POLLOUT, 0};
      socklen_t len = sizeof err;
      err = ::poll(&p, 1, connect_timeout_ms) <= 0                    ? ETIMEDOUT
            : ::getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &len) == 0 ? err
                                                                      : errno;
    }
    if (err != 0) {
      why = std::strerror(err);
      ::close(fd);
      continue;
    }
    const int flags = ::fcntl(fd, F_GETFL);
    ::fcntl(fd, F_SETFL, flags & ~O_NONBLOCK);
    const int one = 1;
    ::setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);  // each command at once
    ::freeaddrinfo(found);
    return std::unique_ptr<PtuLine>(std::make_unique<TcpLine>(fd));
  }
  ::freeaddrinfo(found);
  return MakeError(ErrorCode::kDeviceGone, "cannot connect to the PTU at " + device + ": " + why +
                                               " (is it powered, on this network, and is the "
                                               "port its TCP port, 4000 by default?)");
}

// The device's real trouble, before libserial opens it: libserial's own
// message for a missing device is "Bad file descriptor".
Status CheckSerialDevice(const std::string& device) {
  struct stat st {};
  if (::stat(device.c_str(), &st) != 0) {
    const int err = errno;
    if (err == ENOENT) {
      return MakeError(ErrorCode::kDeviceGone,
                       "cannot open the PTU at " + device +
                           ": no such device (is its serial adapter plugged in? ls "
                           "/dev/serial/by-id lists those that are)");
    }
    return MakeError(ErrorCode::kDeviceGone,
                     "cannot open the PTU at " + device + ": " + std::strerror(err));
  }
  if (!S_ISCHR(st.st_mode)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     device +
                         " is not a serial device (not a character device): set "
                         "pan_tilt.device to the unit's port, e.g. /dev/ttyUSB0");
  }
  if (::access(device.c_str(), R_OK | W_OK) != 0 && errno == EACCES) {
    return MakeError(ErrorCode::kDeviceGone,
                     "permission denied on " + device +
                         ": add this user to the device's group (dialout, as `ls -l " + device +
                         "` shows) and log in again");
  }
  return {};
}

}  // namespace

Result<std::unique_ptr<PtuLine>> PtuLine::Open(const std::string& device, int baud,
                                               int connect_timeout_ms) {
  if (device.rfind("tcp:", 0) == 0) return OpenTcp(device, connect_timeout_ms);
  auto rate = Baud(baud);
  if (!rate) return rate.error();
  if (Status s = CheckSerialDevice(device); !s) return s.error();
  auto port = std::make_unique<LibSerial::SerialPort>();
  try {
    port->Open(device);
    port->SetBaudRate(*rate);
    port->SetCharacterSize(LibSerial::CharacterSize::CHAR_SIZE_8);
    port->SetParity(LibSerial::Parity::PARITY_NONE);
    port->SetStopBits(LibSerial::StopBits::STOP_BITS_1);
    port->SetFlowControl(LibSerial::FlowControl::FLOW_CONTROL_NONE);
    port->FlushIOBuffers();
  } catch (const std::exception& e) {
    return MakeError(ErrorCode::kDeviceGone,
                     "cannot open the PTU at " + device + ": " + e.what() +
                         " (is it plugged in, and is this user in the dialout group?)");
  }
  return std::unique_ptr<PtuLine>(std::make_unique<SerialLine>(std::move(port)));
}

}  // namespace pthead::drivers
