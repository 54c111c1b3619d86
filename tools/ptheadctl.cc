// ptheadctl: the command-line client of ptheadd's JSON-RPC socket.
//
// Exit codes: 0 done; 1 the daemon answered with an error (or the job
// failed or was cancelled); 2 bad command line; 3 no daemon at the socket
// (or it did not answer in time).
#include <poll.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstring>
#include <iomanip>
#include <iostream>
#include <optional>
#include <sstream>

#include "cli_checks.h"
#include "pthead/protocol/jsonrpc.h"
#include "pthead/version.h"

namespace {

using nlohmann::json;
using pthead::protocol::Response;
using pthead::tools::kFinite;
using pthead::tools::kPositive;

constexpr int kExitDaemonError = 1;
constexpr int kExitUsage = 2;
constexpr int kExitNoDaemon = 3;

// One connection to the daemon: requests, their replies, and events.
class Connection {
 public:
  ~Connection() {
    if (fd_ >= 0) ::close(fd_);
  }

  // An error sentence, or empty.
  std::string Open(const std::string& path) {
    fd_ = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    if (path.size() >= sizeof addr.sun_path) return "the socket path is too long";
    std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) {
      if (errno == EACCES || errno == EPERM) {
        return "cannot connect to " + path + ": " + std::strerror(errno) +
               " (this user may not use ptheadd's socket: join the socket's group, see `ls -l " +
               path + "` and server.socket_group)";
      }
      return "cannot connect to " + path + ": " + std::strerror(errno) +
             " (is ptheadd running? start it, or give its socket with --socket)";
    }
    return "";
  }

  // Sends a request and waits up to `timeout_ms` (-1: no limit) for its
  // reply, or for an error the daemon sent without an id (it refused the
  // connection or could not read the line).
  std::string Call(const std::string& method, const json& params, Response* out, int timeout_ms) {
    const int id = next_id_++;
    const std::string line = pthead::protocol::RequestLine(id, method, params) + "\n";
    if (::send(fd_, line.data(), line.size(), MSG_NOSIGNAL) != static_cast<ssize_t>(line.size())) {
      // A refusal may be waiting to be read.
      if (Response r; Next(&r, 0).empty() && r.error && r.id.is_null()) {
        *out = std::move(r);
        return "";
      }
      return std::string("cannot send to the daemon: ") + std::strerror(errno);
    }
    for (;;) {
      Response r;
      if (std::string err = Next(&r, timeout_ms); !err.empty()) {
        if (err != "timeout") return err;
        return "ptheadd did not answer " + method + " within " + std::to_string(timeout_ms / 1000) +
               " s (is it stopped or stuck? see `systemctl status ptheadd`; --timeout waits "
               "longer)";
      }
      if (r.event) continue;
      if (r.id == id || (r.error && r.id.is_null())) {
        *out = std::move(r);
        return "";
      }
    }
  }

  // The next line from the daemon, within `timeout_ms` (-1: no limit);
  // "timeout" when none came.
  std::string Next(Response* out, int timeout_ms) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
    for (;;) {
      if (const size_t nl = buffer_.find('\n'); nl != std::string::npos) {
        auto r = pthead::protocol::ParseResponse(std::string_view(buffer_).substr(0, nl));
        buffer_.erase(0, nl + 1);
        if (!r) return r.error().message;
        *out = std::move(*r);
        return "";
      }
      int wait = -1;
      if (timeout_ms >= 0) {
        wait = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                    deadline - std::chrono::steady_clock::now())
                                    .count());
        if (wait < 0) return "timeout";  // 0: one look at what has come
      }
      pollfd pfd{fd_, POLLIN, 0};
      const int ready = ::poll(&pfd, 1, wait);
      if (ready < 0 && errno == EINTR) continue;
      if (ready == 0) return "timeout";
      char chunk[65536];
      const ssize_t n = ::recv(fd_, chunk, sizeof chunk, 0);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return "the daemon closed the connection";
      buffer_.append(chunk, static_cast<size_t>(n));
    }
  }

 private:
  int fd_ = -1;
  int next_id_ = 1;
  std::string buffer_;
};

std::string Degrees(const json& j, const char* deg, const char* steps) {
  char text[96];
  std::snprintf(text, sizeof text, "%.4f deg (%lld steps)", j.value(deg, 0.0), j.value(steps, 0LL));
  return text;
}

// "pan 4.9968 deg (694 steps), tilt 0.0000 deg (0 steps)"
std::string Where(const json& j) {
  return "pan " + Degrees(j, "pan_deg", "pan_steps") + ", tilt " +
         Degrees(j, "tilt_deg", "tilt_steps");
}

// One line for what move, stop, home, capture and calibrate did.
std::string Summary(const std::string& command, const json& r) {
  if (command == "move") return (r.value("target", false) ? "moving to " : "at ") + Where(r);
  if (command == "home") return "homed: at " + Where(r);
  if (command == "stop") {
    return "stopped at " + Where(r) +
           (r.contains("busy_with")
                ? " (the head is still busy with " + r["busy_with"].get<std::string>() + ")"
                : "");
  }
  if (command == "capture") {
    std::string line = "saved " + r.value("path", "") + " (" + std::to_string(r.value("width", 0)) +
                       "x" + std::to_string(r.value("height", 0)) + ", " +
                       std::to_string(r.value("bit_depth", 8)) + "-bit); ";
    if (r.value("chart_found", false)) return line + "the chart is in view";
    return line + "no chart found" +
           (r.contains("chart_reason") ? ": " + r["chart_reason"].get<std::string>() : "");
  }
  if (command == "calibrate") {
    const std::string id = r["job"].dump();
    return "job " + id + " " + r.value("state", "") + "; follow it with `ptheadctl job get " + id +
           "`";
  }
  return r.dump(2);
}

void PrintStatus(const json& s) {
  std::cout << "state:        " << s.value("state", "?") << "\n";
  std::cout << "pan:          " << Degrees(s, "pan_deg", "pan_steps") << "\n";
  std::cout << "tilt:         " << Degrees(s, "tilt_deg", "tilt_steps") << "\n";
  std::cout << "moving:       " << (s.value("moving", false) ? "yes" : "no") << "\n";
  std::cout << "pan-tilt:     " << s.value("pan_tilt", "?") << "\n";
  std::cout << "camera:       " << s.value("camera", "?") << "\n";
  const json& c = s["calibration"];
  if (c.value("present", false)) {
    std::cout << "calibration:  " << c["created"].get<std::string>() << ", rms "
              << c["rms_px"].get<double>() << " px\n";
  } else {
    std::cout << "calibration:  none\n";
  }
  if (s["job"].is_object()) {
    std::cout << "job:          " << s["job"]["job"] << " " << s["job"]["state"].get<std::string>()
              << ": " << s["job"]["step"]["what"].get<std::string>() << "\n";
  }
  if (s.contains("fault") && s["fault"].is_string()) {
    std::cout << "fault:        " << s["fault"].get<std::string>() << "\n";
  }
  if (s.contains("gone") && s["gone"].is_array() && !s["gone"].empty()) {
    std::string gone;
    for (const json& device : s["gone"]) {
      gone += (gone.empty() ? "" : ", ") + device.get<std::string>();
    }
    std::cout << "gone:         " << gone << " (reopened when back)\n";
  }
  std::cout << "version:      " << s.value("version", "?") << "\n";
}

void PrintCalibration(const json& c) {
  const json& in = c["intrinsics"];
  const json& sd = c["stddev"];
  auto with_sigma = [&](const char* key) {
    char text[96];
    if (sd.is_object()) {
      std::snprintf(text, sizeof text, "%.3f +- %.3f", in[key].get<double>(),
                    sd[key].get<double>());
    } else {
      std::snprintf(text, sizeof text, "%.3f", in[key].get<double>());
    }
    return std::string(text);
  };
  std::cout << "created:      " << c.value("created", "") << " (" << c.value("method", "") << ", "
            << c.value("model", "") << ")\n";
  for (const char* k : {"ku", "kv", "u0", "v0"})
    std::cout << k << ":           " << with_sigma(k) << " px\n";
  std::cout << "camera_from_robot t: " << c["camera_from_robot"]["t"].dump() << " m\n";
  std::cout << "camera_from_world t: " << c["camera_from_world"]["t"].dump() << " m\n";
  const json k = c.value("kinematics", json::object());
  if (k.value("model", "") == "axes") {
    const json ks = sd.is_object() ? sd.value("kinematics", json::object()) : json::object();
    auto value = [&](const char* key, int digits) {
      std::ostringstream o;
      o << std::fixed << std::setprecision(digits) << k.value(key, 0.0);
      if (ks.contains(key)) o << " +- " << ks[key].get<double>();
      return o.str();
    };
    std::cout << "kinematics:   axes, tilt axis skew " << value("axis_skew_deg", 4)
              << " deg, offset " << value("axis_offset_m", 5) << " m\n";
  } else {
    std::cout << "kinematics:   ideal\n";
  }
  std::cout << "rms:          " << c.value("rms_px", 0.0) << " px\n";
  if (c.contains("session") && c["session"].is_string()) {
    std::cout << "session:      " << c["session"].get<std::string>() << "\n";
  }
}

// JSON text, or a discarded value: parse() without exceptions still throws
// out_of_range on numbers like 1e400.
json ParseOrDiscard(const std::string& text) {
  try {
    return json::parse(text, nullptr, false);
  } catch (const json::exception&) {
    return json(json::value_t::discarded);
  }
}

// A one-line progress bar on a terminal; a line a step otherwise.
void DrawProgress(const json& job) {
  const double p = job.value("progress", 0.0);
  if (::isatty(STDERR_FILENO) == 0) {
    std::cerr << static_cast<int>(std::lround(p * 100)) << "% "
              << job["step"].value("what", std::string()) << "\n";
    return;
  }
  const int width = 30;
  const int filled = static_cast<int>(std::lround(p * width));
  std::cerr << "\r[" << std::string(static_cast<size_t>(filled), '#')
            << std::string(static_cast<size_t>(width - filled), ' ') << "] "
            << static_cast<int>(std::lround(p * 100)) << "% "
            << job["step"].value("what", std::string()) << "\x1b[K" << std::flush;
}

int Run(int argc, char** argv) {
  CLI::App app{"ptheadctl: talks to ptheadd over its Unix socket (docs/protocol.md)", "ptheadctl"};
  app.set_version_flag("--version", std::string("ptheadctl ") + pthead::kVersion);
  app.footer(
      "Exit codes: 0 done, 1 the daemon answered an error (or the job failed), 2 bad command "
      "line, 3 no daemon at the socket.");
  std::string socket = "/run/pthead/ptheadd.sock";
  bool raw = false;
  std::optional<double> timeout_s;
  app.add_option("-s,--socket", socket, "The daemon's socket")->capture_default_str();
  app.add_flag("--json", raw, "Print the raw JSON replies");
  app.add_option("--timeout", timeout_s,
                 "Seconds to wait for each answer from the daemon (default 30; 120 for move, "
                 "home, capture, call and each step of calibrate --wait); 0 waits for ever")
      ->check(kFinite & CLI::Range(0.0, 86400.0));

  app.add_subcommand("status", "Show the head, the camera, the calibration and the job");

  auto* move = app.add_subcommand("move", "Move the head (degrees, or steps)");
  std::optional<double> pan_deg, tilt_deg;
  std::optional<long> pan_steps, tilt_steps;
  bool relative = false, no_wait = false;
  move->add_option("--pan", pan_deg, "Pan, degrees")->check(kFinite);
  move->add_option("--tilt", tilt_deg, "Tilt, degrees")->check(kFinite);
  move->add_option("--pan-steps", pan_steps, "Pan, steps")->excludes("--pan");
  move->add_option("--tilt-steps", tilt_steps, "Tilt, steps")->excludes("--tilt");
  move->add_flag("--relative", relative, "From where the head is");
  move->add_flag("--no-wait", no_wait, "Return once the move has started");

  app.add_subcommand("stop", "Halt both axes now, whatever else is going on");
  app.add_subcommand("home", "Home the unit");

  auto* capture = app.add_subcommand("capture", "Save a frame as PNG under the state folder");
  std::string capture_path;
  capture->add_option("--path", capture_path, "PNG path, relative to STATE_DIR/captures");

  auto* calibrate = app.add_subcommand("calibrate", "Run a calibration (a job)");
  std::string motions, method, model, kinematics;
  bool wait = false;
  calibrate->add_option("--motions", motions,
                        "Motions as JSON, e.g. '[{\"tilt_deg\": 5}, {\"pan_deg\": 5}]'");
  calibrate->add_option("--method", method, "lm (default), ea or closed-form");
  calibrate->add_option("--model", model, "pinhole (default), radial2, ...");
  calibrate->add_option("--kinematics", kinematics,
                        "ideal (the config's default) or axes (the tilt axis' skew and offset "
                        "estimated too)");
  calibrate->add_flag("--wait", wait,
                      "Wait for the job, with a progress bar, and print its result");

  auto* calibration = app.add_subcommand("calibration", "The current calibration");
  calibration->require_subcommand(1);
  calibration->add_subcommand("show", "Print it");

  auto* job = app.add_subcommand("job", "A calibration job");
  job->require_subcommand(1);
  int job_id = 0;
  auto* job_get = job->add_subcommand("get", "Its state, progress and result");
  job_get->add_option("ID", job_id, "Job number")->required();
  auto* job_cancel = job->add_subcommand("cancel", "Cancel it (the head stops, then returns)");
  job_cancel->add_option("ID", job_id, "Job number")->required();

  auto* subscribe = app.add_subcommand("subscribe", "Print events as JSON lines");
  std::vector<std::string> topics = {"position", "job", "log"};
  int count = 0;
  double seconds = 0;
  subscribe->add_option("TOPICS", topics, "position, job, log")->capture_default_str();
  subscribe->add_option("--count", count, "Stop after this many events")->check(kPositive);
  subscribe->add_option("--seconds", seconds, "Stop after this long")->check(kPositive);

  auto* call = app.add_subcommand("call", "Call any method with JSON params");
  std::string call_method, params_text = "{}";
  call->add_option("METHOD", call_method, "Method name")->required();
  call->add_option("PARAMS", params_text, "Params as a JSON object")->capture_default_str();

  app.allow_extras();  // an unknown command is named below, with the list
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitUsage;
  }
  if (app.get_subcommands().empty() || !app.remaining().empty()) {
    std::string names;
    for (const CLI::App* sub : app.get_subcommands({})) {
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (app.remaining().empty()) {
      std::cerr << "ptheadctl: a command is needed; the commands are " << names
                << " (see --help)\n";
    } else if (app.get_subcommands().empty()) {
      std::cerr << "ptheadctl: unknown command \"" << app.remaining().front()
                << "\"; the commands are " << names << " (see --help)\n";
    } else {
      std::cerr << "ptheadctl: unexpected \"" << app.remaining().front() << "\" after "
                << app.get_subcommands().front()->get_name() << " (see --help)\n";
    }
    return kExitUsage;
  }

  const std::string command = app.get_subcommands().front()->get_name();
  const bool slow = command == "move" || command == "home" || command == "capture" ||
                    command == "call" || (command == "calibrate" && wait);
  // In ms for poll(): -1 waits for ever.
  const int timeout_ms = timeout_s ? (*timeout_s == 0 ? -1 : static_cast<int>(*timeout_s * 1000))
                                   : (slow ? 120'000 : 30'000);
  std::string rpc = command;
  json params = json::object();
  if (command == "move") {
    if (!pan_deg && !tilt_deg && !pan_steps && !tilt_steps) {
      std::cerr << "ptheadctl: move needs --pan, --tilt, --pan-steps or --tilt-steps\n";
      return kExitUsage;
    }
    if (pan_deg) params["pan_deg"] = *pan_deg;
    if (tilt_deg) params["tilt_deg"] = *tilt_deg;
    if (pan_steps) params["pan_steps"] = *pan_steps;
    if (tilt_steps) params["tilt_steps"] = *tilt_steps;
    if (relative) params["relative"] = true;
    if (no_wait) params["wait"] = false;
  } else if (command == "capture") {
    if (!capture_path.empty()) params["path"] = capture_path;
  } else if (command == "calibrate") {
    if (!motions.empty()) {
      params["motions"] = ParseOrDiscard(motions);
      if (params["motions"].is_discarded()) {
        std::cerr << "ptheadctl: --motions must be JSON, for example '[{\"tilt_deg\": 5}]'\n";
        return kExitUsage;
      }
    }
    if (!method.empty()) params["method"] = method;
    if (!model.empty()) params["model"] = model;
    if (!kinematics.empty()) params["kinematics"] = kinematics;
  } else if (command == "calibration") {
    rpc = "calibration.get";
  } else if (command == "job") {
    rpc = *job_get ? "job.get" : "job.cancel";
    params["job"] = job_id;
  } else if (command == "subscribe") {
    params["topics"] = topics;
  } else if (command == "call") {
    rpc = call_method;
    params = ParseOrDiscard(params_text);
    if (params.is_discarded() || !params.is_object()) {
      std::cerr << "ptheadctl: PARAMS must be a JSON object, for example '{\"pan_deg\": 5}'\n";
      return kExitUsage;
    }
  }

  Connection connection;
  if (std::string err = connection.Open(socket); !err.empty()) {
    std::cerr << "ptheadctl: " << err << "\n";
    return kExitNoDaemon;
  }
  auto fail = [&](const std::string& err) {
    std::cerr << "ptheadctl: " << err << "\n";
    return kExitNoDaemon;
  };
  // calibrate --wait subscribes first, so that no event of its job is missed.
  if (command == "calibrate" && wait) {
    Response r;
    if (std::string err = connection.Call("subscribe", {{"topics", {"job"}}}, &r, timeout_ms);
        !err.empty()) {
      return fail(err);
    }
    if (r.error) {
      std::cerr << "ptheadctl: subscribe failed: " << r.error->message << " (code " << r.error->code
                << ")\n";
      return kExitDaemonError;
    }
  }
  Response reply;
  if (std::string err = connection.Call(rpc, params, &reply, timeout_ms); !err.empty()) {
    return fail(err);
  }
  if (reply.error) {
    if (raw) {
      std::cout << pthead::protocol::ErrorLine(reply.id, *reply.error) << "\n";
    }
    std::cerr << "ptheadctl: " << rpc << " failed: " << reply.error->message << " (code "
              << reply.error->code << ")\n";
    return kExitDaemonError;
  }
  const json& result = *reply.result;

  if (command == "calibrate" && wait) {
    const int id = result["job"].get<int>();
    std::cerr << "job " << id << "\n";
    for (;;) {
      Response r;
      if (std::string err = connection.Next(&r, timeout_ms); !err.empty()) {
        return fail(err == "timeout" ? "ptheadd sent no word of job " + std::to_string(id) +
                                           " for " + std::to_string(timeout_ms / 1000) +
                                           " s (is it stopped or stuck? --timeout waits longer)"
                                     : err);
      }
      if (!r.event || (*r.event)["topic"] != "job" || (*r.event)["job"] != id) continue;
      const json& e = *r.event;
      if (!raw) DrawProgress(e);
      const std::string state = e["state"].get<std::string>();
      if (state == "done" || state == "failed" || state == "cancelled") {
        if (!raw && ::isatty(STDERR_FILENO) != 0) std::cerr << "\n";
        if (state == "done") {
          if (raw) {
            std::cout << e["result"].dump() << "\n";
          } else {
            PrintCalibration(e["result"]);
          }
          return 0;
        }
        std::cerr << "ptheadctl: job " << id << " " << state << ": "
                  << e["error"]["message"].get<std::string>() << "\n";
        return kExitDaemonError;
      }
    }
  }
  if (command == "subscribe") {
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::milliseconds(static_cast<long>(seconds * 1000));
    for (int n = 0; count == 0 || n < count; ++n) {
      int left = -1;
      if (seconds > 0) {
        left = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                    end - std::chrono::steady_clock::now())
                                    .count());
        if (left <= 0) break;
      }
      Response r;
      const std::string err = connection.Next(&r, left);
      if (err == "timeout") break;
      if (!err.empty()) return fail(err);
      if (r.event) std::cout << r.event->dump() << std::endl;
    }
    return 0;
  }
  if (raw) {
    std::cout << result.dump() << "\n";
  } else if (command == "status") {
    PrintStatus(result);
  } else if (command == "calibration") {
    PrintCalibration(result);
  } else {
    std::cout << Summary(command, result) << "\n";
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) { return pthead::tools::RunGuarded("ptheadctl", Run, argc, argv); }
