// Starts ptheadd on the simulated head in a temporary folder and talks to it
// over its socket, as outside tools do. Used by the integration tests
// (tests/daemon, tests/tools) and by the benchmarks (bench/daemon_bench,
// bench/planned_bench), so it reports problems as values, not test failures.
#pragma once

#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <poll.h>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "pthead/protocol/jsonrpc.h"

namespace pthead::test {

using nlohmann::json;

// One client connection.
class RpcClient {
 public:
  explicit RpcClient(const std::string& socket_path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, socket_path.c_str(), sizeof addr.sun_path - 1);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0;
  }
  ~RpcClient() {
    if (fd_ >= 0) ::close(fd_);
  }
  RpcClient(const RpcClient&) = delete;
  RpcClient& operator=(const RpcClient&) = delete;

  [[nodiscard]] bool connected() const { return connected_; }
  // The daemon closed the connection (ReadLine met its end).
  [[nodiscard]] bool closed() const { return closed_; }
  int fd() const { return fd_; }

  bool SendRaw(const std::string& bytes) {
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return false;
      done += static_cast<size_t>(n);
    }
    return true;
  }

  // The next line, or nullopt after `timeout` or when the daemon closed.
  std::optional<std::string> ReadLine(
      std::chrono::milliseconds timeout = std::chrono::seconds(30)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      if (const size_t nl = buffer_.find('\n'); nl != std::string::npos) {
        std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) return std::nullopt;
      pollfd pfd{fd_, POLLIN, 0};
      if (::poll(&pfd, 1, static_cast<int>(left.count())) <= 0) continue;
      char chunk[65536];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n <= 0) {
        closed_ = true;
        return std::nullopt;
      }
      buffer_.append(chunk, static_cast<size_t>(n));
    }
  }

  // Sends a request and returns its reply (the whole object); events that
  // arrive meanwhile are kept for WaitEvent(). A reply with another id than
  // the request's counts in out_of_order().
  json Call(const std::string& method, const json& params = json::object(),
            std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    const int id = next_id_++;
    if (!SendRaw(protocol::RequestLine(id, method, params) + "\n")) return json();
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      auto line = ReadLine(left);
      if (!line) return json();
      json j = json::parse(*line, nullptr, false);
      if (!j.is_object()) continue;
      if (j.contains("method")) {
        events_.push_back(j["params"]);
        continue;
      }
      if (j["id"] == id) return j;
      ++out_of_order_;
    }
  }
  [[nodiscard]] int out_of_order() const { return out_of_order_; }
  // Forgets the events kept so far (a long-running client keeps memory flat).
  void DropEvents() { events_.clear(); }

  // The next event on `topic` that satisfies `pred`, within `timeout`.
  std::optional<json> WaitEvent(const std::string& topic,
                                const std::function<bool(const json&)>& pred,
                                std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      while (!events_.empty()) {
        json e = events_.front();
        events_.erase(events_.begin());
        seen_.push_back(e);
        if (e.value("topic", "") == topic && pred(e)) return e;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
          deadline - std::chrono::steady_clock::now());
      auto line = ReadLine(left);
      if (!line) return std::nullopt;
      json j = json::parse(*line, nullptr, false);
      if (j.is_object() && j.contains("method")) events_.push_back(j["params"]);
    }
  }
  const std::vector<json>& seen() const { return seen_; }

 private:
  int fd_ = -1;
  bool connected_ = false;
  bool closed_ = false;
  int next_id_ = 1;
  int out_of_order_ = 0;
  std::string buffer_;
  std::vector<json> events_, seen_;
};

// Starts a job (`method`: calibrate unless said) on `client`, subscribed to
// the job topic, and waits for it to end: its last event, the call's reply
// where the job was refused, or null when it did not end within `timeout`.
inline json RunJobToEnd(RpcClient& client, const json& params,
                        std::chrono::milliseconds timeout = std::chrono::seconds(120),
                        const std::string& method = "calibrate") {
  const json started = client.Call(method, params);
  if (!started.contains("result")) return started;
  const int id = started["result"]["job"];
  auto end = client.WaitEvent(
      "job",
      [&](const json& e) {
        return e["job"] == id &&
               (e["state"] == "done" || e["state"] == "failed" || e["state"] == "cancelled");
      },
      timeout);
  return end.value_or(json());
}

// The shipped simulated head's config (or another of config/), in `dir`.
inline json SimConfig(const std::filesystem::path& dir, const std::string& source_dir,
                      const std::string& file = "sim-head.json") {
  std::ifstream in(source_dir + "/config/" + file);
  json c = json::parse(in);
  c["socket"] = (dir / "ptheadd.sock").string();
  c["state_dir"] = (dir / "state").string();
  return c;
}

// The simulated head's config, fast: moves and frames 4 times real time.
inline json FastSimConfig(const std::filesystem::path& dir, const std::string& source_dir) {
  json c = SimConfig(dir, source_dir);
  c["log_level"] = "debug";
  c["sim"]["time_scale"] = 4;
  c["sequence"] = {{"settle_ms", 60}};
  return c;
}

// A ptheadd process on a config; stopped with SIGTERM at the end.
class Daemon {
 public:
  // `wrapper` runs it through another program (systemd-socket-activate -l PATH).
  Daemon(const std::filesystem::path& dir, const json& config, std::string binary,
         std::vector<std::string> wrapper = {})
      : dir_(dir), binary_(std::move(binary)), wrapper_(std::move(wrapper)) {
    config_path_ = (dir / "config.json").string();
    std::ofstream(config_path_) << config.dump(2);
    socket_ = config["socket"].get<std::string>();
    error_ = Start();
  }
  ~Daemon() {
    if (pid_ > 0) (void)Terminate();
  }

  // Empty when it serves; else what went wrong, with its log.
  std::string Start() {
    log_ = (dir_ / ("ptheadd-" + std::to_string(starts_++) + ".log")).string();
    pid_ = ::fork();
    if (pid_ == 0) {
      // Dies with the test, and holds none of its pipes.
      ::prctl(PR_SET_PDEATHSIG, SIGKILL);
      std::freopen(log_.c_str(), "w", stderr);
      std::freopen("/dev/null", "w", stdout);
      std::vector<std::string> args = wrapper_;
      args.insert(args.end(), {binary_, "--config", config_path_});
      std::vector<char*> argv;
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      ::execvp(argv[0], argv.data());
      ::_exit(127);
    }
    // Ready when the socket answers.
    for (int i = 0; i < 200; ++i) {
      RpcClient probe(socket_);
      if (probe.connected()) return "";
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return "ptheadd exited at start-up: " + Log();
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(25));
    }
    return "ptheadd did not start serving: " + Log();
  }
  [[nodiscard]] const std::string& error() const { return error_; }

  // SIGTERM, then the exit status (-1 if it did not exit within 15 s).
  int Terminate() { return Signal(SIGTERM); }
  int Signal(int sig) {
    if (pid_ <= 0) return -1;
    ::kill(pid_, sig);
    for (int i = 0; i < 1500; ++i) {
      int status = 0;
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
    pid_ = -1;
    return -1;
  }

  [[nodiscard]] const std::string& socket() const { return socket_; }
  [[nodiscard]] pid_t pid() const { return pid_; }
  // The process's peak resident memory (VmHWM), in KiB; 0 if unknown.
  [[nodiscard]] long PeakRssKib() const {
    std::ifstream in("/proc/" + std::to_string(pid_) + "/status");
    for (std::string line; std::getline(in, line);) {
      if (line.rfind("VmHWM:", 0) == 0) return std::stol(line.substr(6));
    }
    return 0;
  }
  [[nodiscard]] std::string Log() const {
    std::ifstream in(log_);
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

 private:
  std::filesystem::path dir_;
  std::string binary_;
  std::vector<std::string> wrapper_;
  std::string config_path_, socket_, log_, error_;
  pid_t pid_ = -1;
  int starts_ = 0;
};

}  // namespace pthead::test
