// ptheadctl: the command-line client of ptheadd's JSON-RPC socket.
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <cstring>
#include <iostream>

#include "pthead/protocol/jsonrpc.h"
#include "pthead/version.h"

namespace {

using nlohmann::json;

constexpr int kExitDaemonError = 1;  // the daemon answered with an error
constexpr int kExitUsage = 2;        // bad command line
constexpr int kExitNoDaemon = 3;     // no daemon at the socket

struct Connection {
  int fd = -1;
  ~Connection() {
    if (fd >= 0) ::close(fd);
  }
};

// Sends one request and reads its reply; an error string on failure.
std::string Call(const std::string& socket_path, const std::string& method, const json& params,
                 pthead::protocol::Response* out) {
  Connection c;
  c.fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  if (socket_path.size() >= sizeof addr.sun_path) return "the socket path is too long";
  std::strncpy(addr.sun_path, socket_path.c_str(), sizeof addr.sun_path - 1);
  if (::connect(c.fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
    return "cannot connect to " + socket_path + ": " + std::strerror(errno) +
           " (is ptheadd running? start it, or give its socket with --socket)";
  }
  const std::string line = pthead::protocol::RequestLine(1, method, params) + "\n";
  if (::send(c.fd, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) {
    return "cannot send to " + socket_path + ": " + std::strerror(errno);
  }
  std::string buffer;
  char chunk[4096];
  for (;;) {
    const ssize_t n = ::recv(c.fd, chunk, sizeof chunk, 0);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return "the daemon closed the connection before answering";
    buffer.append(chunk, static_cast<size_t>(n));
    size_t nl;
    while ((nl = buffer.find('\n')) != std::string::npos) {
      auto r = pthead::protocol::ParseResponse(std::string_view(buffer).substr(0, nl));
      buffer.erase(0, nl + 1);
      if (!r) return r.error().message;
      if (r->event) continue;  // notifications are not the reply
      *out = *r;
      return "";
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"ptheadctl: talks to ptheadd over its Unix socket (docs/protocol.md)", "ptheadctl"};
  app.set_version_flag("--version", std::string("ptheadctl ") + pthead::kVersion);
  std::string socket = "/run/pthead/ptheadd.sock";
  bool raw = false;
  app.add_option("-s,--socket", socket, "The daemon's socket")->capture_default_str();
  app.add_flag("--json", raw, "Print the raw JSON reply");
  app.require_subcommand(1);
  auto* status = app.add_subcommand("status", "Show the head, the camera and the calibration");
  std::string method, params_text = "{}";
  auto* call = app.add_subcommand("call", "Call any method with JSON params");
  call->add_option("METHOD", method, "Method name")->required();
  call->add_option("PARAMS", params_text, "Params as a JSON object")->capture_default_str();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitUsage;
  }
  json params = json::object();
  if (*status) method = "status";
  if (*call) {
    params = json::parse(params_text, nullptr, false);
    if (params.is_discarded() || !params.is_object()) {
      std::cerr << "ptheadctl: PARAMS must be a JSON object, for example '{\"pan_deg\": 5}'\n";
      return kExitUsage;
    }
  }
  pthead::protocol::Response reply;
  if (const std::string err = Call(socket, method, params, &reply); !err.empty()) {
    std::cerr << "ptheadctl: " << err << "\n";
    return kExitNoDaemon;
  }
  if (reply.error) {
    std::cerr << "ptheadctl: " << method << " failed: " << reply.error->message << " (code "
              << reply.error->code << ")\n";
    if (raw) std::cout << pthead::protocol::ErrorLine(reply.id, *reply.error) << "\n";
    return kExitDaemonError;
  }
  std::cout << (raw ? reply.result->dump() : reply.result->dump(2)) << "\n";
  return 0;
}
