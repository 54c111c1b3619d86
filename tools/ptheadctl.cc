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
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "calibration_text.h"
#include "cli_checks.h"
#include "comparison_text.h"
#include "pthead/files.h"
#include "pthead/protocol/jsonrpc.h"
#include "pthead/version.h"
#include "verification_text.h"

namespace {

using nlohmann::json;
using pthead::protocol::Response;
using pthead::tools::kFinite;
using pthead::tools::kInteger;
using pthead::tools::kNonEmpty;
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
  std::cout << "created:      " << c.value("created", "") << " (" << c.value("method", "") << ", "
            << c.value("model", "") << ")\n";
  std::cout.flush();
  pthead::tools::PrintCalibrationBody(c);
  std::fflush(stdout);
  if (c.contains("session") && c["session"].is_string()) {
    std::cout << "session:      " << c["session"].get<std::string>() << "\n";
  }
  if (c.contains("report_path") && c["report_path"].is_string()) {
    std::cout << "report:       " << c["report_path"].get<std::string>() << "\n";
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

// The client every subcommand talks to the daemon through: the connection
// (opened on first use) and the global options.
class Client {
 public:
  Client(std::string socket, bool raw, std::optional<double> timeout_s)
      : socket_(std::move(socket)), raw_(raw), timeout_s_(timeout_s) {}

  [[nodiscard]] bool raw() const { return raw_; }
  // In ms for poll(): -1 waits for ever. Slow methods (the hardware's) get
  // 120 s by default, the rest 30 s.
  [[nodiscard]] int TimeoutMs(bool slow) const {
    if (timeout_s_) return *timeout_s_ == 0 ? -1 : static_cast<int>(*timeout_s_ * 1000);
    return slow ? 120'000 : 30'000;
  }

  // The method's result; or nullopt, having said why, with *exit the code.
  std::optional<json> Call(const std::string& method, const json& params, bool slow, int* exit) {
    if (!open_) {
      if (std::string err = connection_.Open(socket_); !err.empty()) {
        *exit = NoDaemon(err);
        return std::nullopt;
      }
      open_ = true;
    }
    Response reply;
    if (std::string err = connection_.Call(method, params, &reply, TimeoutMs(slow)); !err.empty()) {
      *exit = NoDaemon(err);
      return std::nullopt;
    }
    if (reply.error) {
      if (raw_) std::cout << pthead::protocol::ErrorLine(reply.id, *reply.error) << "\n";
      std::cerr << "ptheadctl: " << method << " failed: " << reply.error->message << " (code "
                << reply.error->code << ")\n";
      *exit = kExitDaemonError;
      return std::nullopt;
    }
    return *reply.result;
  }

  // Calls the method and prints its result with `print` (the JSON with --json).
  int CallAndPrint(const std::string& method, const json& params, bool slow,
                   const std::function<void(const json&)>& print) {
    int exit = 0;
    auto result = Call(method, params, slow, &exit);
    if (!result) return exit;
    if (raw_) {
      std::cout << result->dump() << "\n";
    } else {
      print(*result);
    }
    return 0;
  }

  // The next event within `timeout_ms`; "timeout" or an error sentence otherwise.
  std::string NextEvent(json* event, int timeout_ms) {
    for (;;) {
      Response r;
      if (std::string err = connection_.Next(&r, timeout_ms); !err.empty()) return err;
      if (r.event) {
        *event = *r.event;
        return "";
      }
    }
  }

  static int NoDaemon(const std::string& err) {
    std::cerr << "ptheadctl: " << err << "\n";
    return kExitNoDaemon;
  }
  static int Usage(const std::string& err) {
    std::cerr << "ptheadctl: " << err << "\n";
    return kExitUsage;
  }

 private:
  std::string socket_;
  bool raw_;
  std::optional<double> timeout_s_;
  Connection connection_;
  bool open_ = false;
};

// Each subcommand's handler, by the CLI11 subcommand it runs for. A handler
// owns its options (shared with the parser) and runs once they are parsed.
using Handler = std::function<int(Client&)>;
using Handlers = std::map<const CLI::App*, Handler>;

void PrintLine(const std::string& line) { std::cout << line << "\n"; }

void AddStatus(CLI::App& app, Handlers& handlers) {
  auto* sub =
      app.add_subcommand("status", "Show the head, the camera, the calibration and the job");
  handlers[sub] = [](Client& s) {
    return s.CallAndPrint("status", json::object(), false, PrintStatus);
  };
}

void AddMove(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand("move", "Move the head (degrees, or steps)");
  struct Options {
    std::optional<double> pan_deg, tilt_deg;
    std::optional<long> pan_steps, tilt_steps;
    bool relative = false, no_wait = false;
  };
  auto o = std::make_shared<Options>();
  sub->add_option("--pan", o->pan_deg, "Pan, degrees")->check(kFinite);
  sub->add_option("--tilt", o->tilt_deg, "Tilt, degrees")->check(kFinite);
  sub->add_option("--pan-steps", o->pan_steps, "Pan, steps")->check(kInteger)->excludes("--pan");
  sub->add_option("--tilt-steps", o->tilt_steps, "Tilt, steps")
      ->check(kInteger)
      ->excludes("--tilt");
  sub->add_flag("--relative", o->relative, "From where the head is");
  sub->add_flag("--no-wait", o->no_wait, "Return once the move has started");
  handlers[sub] = [o](Client& s) {
    if (!o->pan_deg && !o->tilt_deg && !o->pan_steps && !o->tilt_steps) {
      return Client::Usage("move needs --pan, --tilt, --pan-steps or --tilt-steps");
    }
    json params = json::object();
    if (o->pan_deg) params["pan_deg"] = *o->pan_deg;
    if (o->tilt_deg) params["tilt_deg"] = *o->tilt_deg;
    if (o->pan_steps) params["pan_steps"] = *o->pan_steps;
    if (o->tilt_steps) params["tilt_steps"] = *o->tilt_steps;
    if (o->relative) params["relative"] = true;
    if (o->no_wait) params["wait"] = false;
    return s.CallAndPrint("move", params, true, [](const json& r) {
      PrintLine((r.value("target", false) ? "moving to " : "at ") + Where(r));
    });
  };
}

void AddStopAndHome(CLI::App& app, Handlers& handlers) {
  auto* stop = app.add_subcommand("stop", "Halt both axes now, whatever else is going on");
  handlers[stop] = [](Client& s) {
    return s.CallAndPrint("stop", json::object(), false, [](const json& r) {
      PrintLine("stopped at " + Where(r) +
                (r.contains("busy_with")
                     ? " (the head is still busy with " + r["busy_with"].get<std::string>() + ")"
                     : ""));
    });
  };
  auto* home = app.add_subcommand("home", "Home the unit");
  handlers[home] = [](Client& s) {
    return s.CallAndPrint("home", json::object(), true,
                          [](const json& r) { PrintLine("homed: at " + Where(r)); });
  };
}

void AddCapture(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand("capture", "Save a frame as PNG under the state folder");
  auto path = std::make_shared<std::string>();
  sub->add_option("--path", *path, "PNG path, relative to STATE_DIR/captures")->check(kNonEmpty);
  handlers[sub] = [path](Client& s) {
    json params = json::object();
    if (!path->empty()) params["path"] = *path;
    return s.CallAndPrint("capture", params, true, [](const json& r) {
      std::string line = "saved " + r.value("path", "") + " (" +
                         std::to_string(r.value("width", 0)) + "x" +
                         std::to_string(r.value("height", 0)) + ", " +
                         std::to_string(r.value("bit_depth", 8)) + "-bit); ";
      if (r.value("chart_found", false)) return PrintLine(line + "the chart is in view");
      PrintLine(line + "no chart found" +
                (r.contains("chart_reason") ? ": " + r["chart_reason"].get<std::string>() : ""));
    });
  };
}

// A sequence's sigmas for a table: ku, kv, u0, v0 (px), and the hand-eye
// translation (mm, the norm of its three sigmas) and rotation (degrees).
std::vector<double> Sigmas(const json& sd) {
  auto norm = [](const json& v) {
    return std::hypot(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
  };
  return {sd["ku"].get<double>(),
          sd["kv"].get<double>(),
          sd["u0"].get<double>(),
          sd["v0"].get<double>(),
          1e3 * norm(sd["camera_from_robot"]["translation_m"]),
          norm(sd["camera_from_robot"]["rotation_deg"])};
}

// Columns of sigmas side by side, with the seconds (null: unknown) below.
void PrintSigmaTable(const std::vector<std::string>& heads, const std::vector<json>& stddevs,
                     const std::vector<json>& seconds) {
  static const char* kRows[] = {"sigma ku (px)", "sigma kv (px)",   "sigma u0 (px)",
                                "sigma v0 (px)", "hand-eye t (mm)", "hand-eye r (deg)"};
  // Each column as wide as its header and two spaces, at least 12: headers
  // never run together.
  std::vector<int> widths;
  for (const std::string& h : heads) widths.push_back(std::max(12, static_cast<int>(h.size()) + 2));
  std::printf("%-18s", "");
  for (size_t i = 0; i < heads.size(); ++i) std::printf("%*s", widths[i], heads[i].c_str());
  std::printf("\n");
  std::vector<std::vector<double>> columns;
  for (const json& sd : stddevs) columns.push_back(Sigmas(sd));
  for (size_t r = 0; r < 6; ++r) {
    std::printf("%-18s", kRows[r]);
    for (size_t i = 0; i < columns.size(); ++i) std::printf("%*.4f", widths[i], columns[i][r]);
    std::printf("\n");
  }
  std::printf("%-18s", "seconds");
  for (size_t i = 0; i < seconds.size(); ++i) {
    if (seconds[i].is_number()) {
      std::printf("%*.1f", widths[i], seconds[i].get<double>());
    } else {
      std::printf("%*s", widths[i], "?");
    }
  }
  std::printf("\n");
  std::fflush(stdout);
}

// calibration.plan's answer: the paper's sequence against the plan.
void PrintPlan(const json& p) {
  if (p["estimate"].value("paper_sequence_run", false)) {
    PrintLine("no calibration yet: the daemon ran the paper's sequence first, for an estimate");
  }
  const int frames = p.value("frames_per_view", 1);
  std::string planned = "planned, " + std::to_string(p["views"].get<int>()) + " views";
  if (frames > 1) planned += " of " + std::to_string(frames) + " frames";
  PrintSigmaTable({"paper's sequence", planned},
                  {p["paper"]["predicted_stddev"], p["predicted_stddev"]},
                  {p["paper"]["predicted_seconds"], p["predicted_seconds"]});
  std::printf(
      "predicted at %.4f px image noise a view (the paper's %.4f), from the calibration "
      "of %s\n",
      p["image_sigma_px"].get<double>(), p["paper"].value("image_sigma_px", 0.0),
      p["estimate"].value("calibration", "").c_str());
  if (const json& noise = p.value("image_noise", json()); noise.is_object()) {
    std::printf(
        "frames a view chosen within max_seconds: of the noise, %.4f px is fresh in every "
        "frame and %.4f px repeats\n",
        noise["fresh_px"].get<double>(), noise["repeating_px"].get<double>());
  }
  if (p["frame_period_s"].is_null()) {
    PrintLine("(the frame period is not known yet: the seconds leave the frames out)");
  }
  std::fflush(stdout);
}

// Follows job `id` (subscribed to jobs) to its end, with a progress bar;
// prints its result with `print`, which gives the exit code.
int FollowJob(Client& s, int id, const std::function<int(const json&)>& print) {
  std::cerr << "job " << id << "\n";
  const int timeout_ms = s.TimeoutMs(true);
  for (;;) {
    json e;
    if (std::string err = s.NextEvent(&e, timeout_ms); !err.empty()) {
      return Client::NoDaemon(err == "timeout"
                                  ? "ptheadd sent no word of job " + std::to_string(id) + " for " +
                                        std::to_string(timeout_ms / 1000) +
                                        " s (is it stopped or stuck? --timeout waits longer)"
                                  : err);
    }
    if (e["topic"] != "job" || e["job"] != id) continue;
    if (!s.raw()) DrawProgress(e);
    const std::string state = e["state"].get<std::string>();
    if (state != "done" && state != "failed" && state != "cancelled") continue;
    if (!s.raw() && ::isatty(STDERR_FILENO) != 0) std::cerr << "\n";
    if (state == "done") {
      if (s.raw()) std::cout << e["result"].dump() << "\n" << std::flush;
      return print(e["result"]);
    }
    std::cerr << "ptheadctl: job " << id << " " << state << ": "
              << e["error"]["message"].get<std::string>() << "\n";
    return kExitDaemonError;
  }
}

// Starts a job with `method`. With `wait`, follows it to its end and prints
// its result with `print` (which gives the exit code); else prints its
// number, and how to follow it.
int RunJob(Client& s, const std::string& method, const json& params, bool wait,
           const std::function<int(const json&)>& print) {
  int exit = 0;
  if (wait) {  // subscribe first, so that no event of the job is missed
    if (!s.Call("subscribe", {{"topics", {"job"}}}, false, &exit)) return exit;
  }
  auto started = s.Call(method, params, wait, &exit);
  if (!started) return exit;
  const int id = (*started)["job"].get<int>();
  if (wait) return FollowJob(s, id, print);
  if (s.raw()) {
    std::cout << started->dump() << "\n";
  } else {
    PrintLine("job " + std::to_string(id) + " " + started->value("state", "") +
              "; follow it with `ptheadctl job get " + std::to_string(id) + "`");
  }
  return 0;
}

struct CalibrateOptions {
  std::string motions, method, model, kinematics, objective;
  std::optional<int> frames_per_view, views;
  std::optional<double> max_seconds;
  bool wait = false, planned = false, scene = false;
  std::vector<int> grid;
  std::vector<double> span;
};

// The --planned and --scene options of `calibrate`, each needing its flag.
void AddCalibrateKindOptions(CLI::App* sub, CalibrateOptions& o) {
  auto* motions = sub->add_option("--motions", o.motions,
                                  "Motions as JSON, e.g. '[{\"tilt_deg\": 5}, {\"pan_deg\": 5}]'");
  auto* planned = sub->add_flag(
      "--planned", o.planned,
      "Plan the views for accuracy (the paper's sequence runs first when there is no "
      "calibration): show the predicted sigmas, calibrate, and show the achieved ones (waits)");
  planned->excludes(motions);
  auto* scene = sub->add_flag(
      "--scene", o.scene,
      "Calibrate on the scene the head sees, without a chart: a grid of views around where "
      "the head is (docs/calibration.md, \"Calibrating on the scene\")");
  scene->excludes(motions)->excludes(planned);
  sub->add_option("--grid", o.grid, "--scene: views along pan and tilt, e.g. 5,5 (the default)")
      ->expected(2)
      ->delimiter(',')
      ->check(CLI::Range(2, 9))
      ->needs(scene);
  sub->add_option("--span", o.span,
                  "--scene: degrees each way from where the head is, pan,tilt (default 20,20)")
      ->expected(2)
      ->delimiter(',')
      ->check(CLI::Range(1.0, 90.0))
      ->needs(scene);
  sub->add_option("--views", o.views, "--planned: how many views, the start among them (default 8)")
      ->check(kInteger & CLI::Range(3, 16))
      ->needs(planned);
  sub->add_option("--objective", o.objective,
                  "--planned: balanced (default), hand_eye or intrinsics")
      ->needs(planned);
  sub->add_option("--max-seconds", o.max_seconds,
                  "--planned: the best plan of 3 to N views, and of 1 to 4 frames a view "
                  "(unless --frames-per-view), that takes at most S seconds")
      ->check(kPositive)
      ->needs(planned);
}

// A planned calibration: the plan's predicted sigmas first, then the job and the achieved ones.
int RunPlannedCalibrate(Client& s, const CalibrateOptions& o, json params) {
  json plan = json::object();
  if (o.views) plan["views"] = *o.views;
  if (!o.objective.empty()) plan["objective"] = o.objective;
  if (o.max_seconds) plan["max_seconds"] = *o.max_seconds;
  if (o.frames_per_view) plan["frames_per_view"] = *o.frames_per_view;
  int exit = 0;
  auto predicted = s.Call("calibration.plan", plan, true, &exit);
  if (!predicted) return exit;
  if (s.raw()) {
    std::cout << predicted->dump() << "\n";
  } else {
    PrintPlan(*predicted);
  }
  params.update(plan);
  params["motions"] = "planned";
  params["views"] = (*predicted)["views"];  // as many as the plan within max_seconds has
  return RunJob(s, "calibrate", params, true, [&s](const json& c) {
    if (s.raw()) return 0;
    PrintCalibration(c);
    PrintSigmaTable({"predicted", "achieved"}, {c["predicted_stddev"], c["stddev"]},
                    {c["predicted_seconds"], c["seconds"]});
    return 0;
  });
}

void AddCalibrate(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand("calibrate", "Run a calibration (a job)");
  auto o = std::make_shared<CalibrateOptions>();
  AddCalibrateKindOptions(sub, *o);
  sub->add_option("--method", o->method, "lm (default), ea or closed-form");
  sub->add_option("--model", o->model, "pinhole (default), radial2, ...");
  sub->add_option("--kinematics", o->kinematics,
                  "ideal (the config's default) or axes (the tilt axis' skew and offset "
                  "estimated too)");
  sub->add_option("--frames-per-view", o->frames_per_view,
                  "Frames at each view, their corners averaged (default the config's, 1)")
      ->check(kInteger & CLI::Range(1, 64));
  sub->add_flag("--wait", o->wait, "Wait for the job, with a progress bar, and print its result");
  handlers[sub] = [o](Client& s) {
    json params = json::object();
    if (!o->motions.empty()) {
      params["motions"] = ParseOrDiscard(o->motions);
      if (params["motions"].is_discarded()) {
        return Client::Usage("--motions must be JSON, for example '[{\"tilt_deg\": 5}]'");
      }
    }
    if (!o->method.empty()) params["method"] = o->method;
    if (!o->model.empty()) params["model"] = o->model;
    if (!o->kinematics.empty()) params["kinematics"] = o->kinematics;
    if (o->frames_per_view) params["frames_per_view"] = *o->frames_per_view;
    if (o->scene) {
      params["target"] = "scene";
      if (!o->grid.empty()) params["grid"] = o->grid;
      if (!o->span.empty()) params["span_deg"] = o->span;
    }
    if (o->planned) return RunPlannedCalibrate(s, *o, params);
    return RunJob(s, "calibrate", params, o->wait, [&s](const json& c) {
      if (!s.raw()) PrintCalibration(c);
      return 0;
    });
  };
}

void AddVerify(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand(
      "verify",
      "Check the calibration on new views (a job): planned within the limits, the chart in view; "
      "or, with --scene, on the scene the head sees");
  struct Options {
    int views = 4;
    std::optional<double> tolerance;
    bool wait = false, scene = false, reference = false;
    std::vector<int> grid;
    std::vector<double> span;
  };
  auto o = std::make_shared<Options>();
  auto* views = sub->add_option("--views", o->views, "How many views, 3 to 32")
                    ->capture_default_str()
                    ->check(kInteger & CLI::Range(3, 32));
  auto* scene = sub->add_flag(
      "--scene", o->scene,
      "Without a chart: say whether the camera changed since the calibration's reference (a "
      "scene calibration's own views; after a chart's, the first check records it) "
      "(docs/calibration.md)");
  scene->excludes(views);
  sub->add_flag("--reference", o->reference,
                "--scene: record a new reference, even where the calibration has one")
      ->needs(scene);
  sub->add_option("--grid", o->grid, "--scene: a new reference's poses along pan and tilt (2,2)")
      ->expected(2)
      ->delimiter(',')
      ->check(CLI::Range(2, 9))
      ->needs(scene);
  sub->add_option("--span", o->span,
                  "--scene: a new reference's degrees each way from where the head is (10,10)")
      ->expected(2)
      ->delimiter(',')
      ->check(CLI::Range(1.0, 90.0))
      ->needs(scene);
  sub->add_option("--tolerance", o->tolerance,
                  "The largest factor (the error against its expectation) that is still ok; "
                  "default 1.5")
      ->check(pthead::tools::Within(1, 100));
  sub->add_flag("--wait", o->wait,
                "Wait for the job, with a progress bar, and print the verdict (exit 4 when worse "
                "than expected, or changed)");
  handlers[sub] = [o](Client& s) {
    json params = json::object();
    if (o->scene) {
      params["target"] = "scene";
      if (o->reference) params["reference"] = true;
      if (!o->grid.empty()) params["grid"] = o->grid;
      if (!o->span.empty()) params["span_deg"] = o->span;
    } else {
      params["views"] = o->views;
    }
    if (o->tolerance) params["tolerance"] = *o->tolerance;
    return RunJob(s, "verify", params, o->wait, [&s, scene = o->scene](const json& v) {
      if (!s.raw()) {
        if (scene) {
          pthead::tools::PrintSceneCheck(v);
        } else {
          pthead::tools::PrintVerification(v);
        }
      }
      return pthead::tools::VerdictExit(v);
    });
  };
}

void AddPoint(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand(
      "point",
      "Aim the head so that a point is imaged at the principal point (needs a calibration)");
  struct Options {
    std::vector<double> pixel, world;
    std::optional<double> depth_m;
  };
  auto o = std::make_shared<Options>();
  auto* pixel =
      sub->add_option("--pixel", o->pixel, "U V: a pixel of the image the camera sees now")
          ->expected(2)
          ->check(kFinite);
  sub->add_option("--world", o->world, "X Y Z: a point of the calibration's world frame, metres")
      ->expected(3)
      ->check(kFinite)
      ->excludes(pixel);
  sub->add_option("--depth", o->depth_m,
                  "With --pixel: metres along the optical axis (default: where the pixel's ray "
                  "meets the chart's plane)")
      ->check(kPositive)
      ->needs(pixel);
  handlers[sub] = [o](Client& s) {
    json params = json::object();
    if (!o->pixel.empty()) params["pixel"] = o->pixel;
    if (!o->world.empty()) params["world"] = o->world;
    if (o->depth_m) params["depth_m"] = *o->depth_m;
    if (params.empty()) return Client::Usage("point needs --pixel U V or --world X Y Z");
    return s.CallAndPrint("point", params, true, [](const json& r) {
      std::ostringstream line;
      line << std::fixed << std::setprecision(2) << "at " << Where(r["position"])
           << "; the point is predicted at (" << r["predicted_pixel"][0].get<double>() << ", "
           << r["predicted_pixel"][1].get<double>() << ") px";
      if (r["predicted_error_px"].is_number()) {
        line << std::setprecision(3) << " +- " << r["predicted_error_px"].get<double>() << " px";
      }
      PrintLine(line.str());
      for (const json& w : r.value("warnings", json::array())) {
        if (w.is_string()) PrintLine("warning: " + w.get<std::string>());
      }
    });
  };
}

// `calibration plan`: the prediction alone (calibration.plan).
void AddCalibrationPlan(CLI::App* parent, Handlers& handlers) {
  auto* planner = parent->add_subcommand(
      "plan",
      "Predict the sigmas of a planned calibration beside the paper's sequence's (nothing moves "
      "unless there is no calibration yet: the paper's sequence then runs first)");
  struct PlanOptions {
    std::optional<int> views;
    std::string objective;
    std::optional<double> max_seconds, image_sigma_px;
    std::optional<int> frames_per_view;
  };
  auto po = std::make_shared<PlanOptions>();
  planner->add_option("--views", po->views, "How many views, the start among them (default 8)")
      ->check(kInteger & CLI::Range(3, 16));
  planner->add_option("--objective", po->objective, "balanced (default), hand_eye or intrinsics");
  planner
      ->add_option("--max-seconds", po->max_seconds,
                   "The best plan of 3 to N views, and of 1 to 4 frames a view, that takes "
                   "at most S seconds")
      ->check(kPositive);
  planner
      ->add_option("--frames-per-view", po->frames_per_view,
                   "Frames a view, their corners averaged (default: the config's; with "
                   "--max-seconds, chosen)")
      ->check(kInteger & CLI::Range(1, 64));
  planner
      ->add_option("--image-sigma", po->image_sigma_px,
                   "Image noise, px (default: what the calibration measured)")
      ->check(kPositive);
  handlers[planner] = [po](Client& s) {
    json params = json::object();
    if (po->views) params["views"] = *po->views;
    if (!po->objective.empty()) params["objective"] = po->objective;
    if (po->max_seconds) params["max_seconds"] = *po->max_seconds;
    if (po->image_sigma_px) params["image_sigma_px"] = *po->image_sigma_px;
    if (po->frames_per_view) params["frames_per_view"] = *po->frames_per_view;
    return s.CallAndPrint("calibration.plan", params, true, PrintPlan);
  };
}

// `calibration export`: the calibration in another stack's format, printed
// or written whole over nothing but a regular file.
void AddCalibrationExport(CLI::App* parent, Handlers& handlers) {
  auto* exporter =
      parent->add_subcommand("export", "Write it in a format other stacks read: opencv, ros or tf");
  struct Options {
    std::string format, output, camera_name, parent_frame, child_frame;
  };
  auto o = std::make_shared<Options>();
  exporter
      ->add_option("--format", o->format,
                   "opencv (cv::FileStorage YAML), ros (camera_info YAML) or tf "
                   "(static_transform_publisher and a URDF joint)")
      ->required();
  exporter->add_option("-o,--output", o->output, "File to write (default: standard output)")
      ->check(kNonEmpty);
  exporter->add_option("--camera-name", o->camera_name, "ros: camera_name (default pthead)")
      ->check(kNonEmpty);
  exporter
      ->add_option("--parent-frame", o->parent_frame,
                   "tf: the robot frame's name (default pthead_robot)")
      ->check(kNonEmpty);
  exporter
      ->add_option("--child-frame", o->child_frame,
                   "tf: the camera optical frame's name (default pthead_camera_optical)")
      ->check(kNonEmpty);
  handlers[exporter] = [o](Client& s) {
    json params = {{"format", o->format}};
    if (!o->camera_name.empty()) params["camera_name"] = o->camera_name;
    if (!o->parent_frame.empty()) params["parent_frame"] = o->parent_frame;
    if (!o->child_frame.empty()) params["child_frame"] = o->child_frame;
    int exit = 0;
    auto r = s.Call("calibration.export", params, false, &exit);
    if (!r) return exit;
    const std::string text = r->value("text", "");
    if (o->output.empty()) {
      std::cout << text;
      return 0;
    }
    // Whole or not at all, and only over a regular file.
    if (pthead::Status st = pthead::WriteFileAtomically(o->output, text); !st) {
      std::cerr << "ptheadctl: " << st.error().message << "\n";
      return kExitDaemonError;
    }
    PrintLine("wrote " + o->output + " (" + r->value("format", "") + ")");
    return 0;
  };
}

// calibration.history: a line a check.
void PrintHistory(const json& r) {
  const json& checks = r["checks"];
  PrintLine("the calibration of " + r.value("calibration", "") + ": " +
            std::to_string(checks.size()) + (checks.size() == 1 ? " check" : " checks"));
  for (const json& c : checks) {
    std::printf("  %s  %-5s %-9s", c.value("session", "").c_str(), c.value("target", "").c_str(),
                c.value("verdict", "").c_str());
    if (c["factor"].is_number()) std::printf(" factor %.2f", c["factor"].get<double>());
    if (c.contains("change")) {
      const json& d = c["change"];
      std::printf(", change factor %.2f: ku %+.2f px, camera turned %.4f deg",
                  c.value("change_factor", 0.0), d["ku"][0].get<double>(),
                  d.value("camera_turn_angle_deg", 0.0));
    }
    std::printf("\n");
  }
  std::fflush(stdout);
}

// `calibration list`, `calibration history [SESSION]` and `calibration use
// SESSION`: the calibrations kept in their sessions, a calibration's checks,
// and one made current again.
void AddCalibrationHistory(CLI::App* parent, Handlers& handlers) {
  auto* list = parent->add_subcommand(
      "list", "The calibrations kept in their sessions, oldest first (* the current one)");
  handlers[list] = [](Client& s) {
    return s.CallAndPrint("calibration.list", json::object(), false, [](const json& r) {
      const json& all = r["calibrations"];
      if (all.empty()) PrintLine("no calibration is kept yet: run one with `ptheadctl calibrate`");
      for (const json& c : all) {
        const json verdict = c.value("verdict", json());
        std::printf("%s %s  %s: %s, %s, %s, %zu views, rms %.4f px",
                    c.value("current", false) ? "*" : " ", c.value("session", "").c_str(),
                    verdict.is_string() ? verdict.get<std::string>().c_str() : "no verdict",
                    c.value("method", "").c_str(), c.value("model", "").c_str(),
                    c.value("kinematics", "").c_str(), c.value("views", std::size_t{0}),
                    c.value("rms_px", 0.0));
        if (c["verify"].is_object()) {
          std::printf("; verified %s (factor %.2f)", c["verify"].value("verdict", "").c_str(),
                      c["verify"].value("factor", 0.0));
        }
        std::printf("\n");
      }
      std::fflush(stdout);
    });
  };
  auto* history = parent->add_subcommand(
      "history", "The checks of a calibration (verify, and verify --scene), oldest first");
  auto which = std::make_shared<std::string>("current");
  history->add_option("SESSION", *which, "A kept calibration's session, sessions/NAME, or current")
      ->capture_default_str();
  handlers[history] = [which](Client& s) {
    return s.CallAndPrint("calibration.history", {{"calibration", *which}}, false, PrintHistory);
  };
  auto* use = parent->add_subcommand(
      "use", "Make a kept calibration the current one again (as calibration list names it)");
  auto session = std::make_shared<std::string>();
  use->add_option("SESSION", *session, "Its session, sessions/NAME")->required();
  handlers[use] = [session](Client& s) {
    return s.CallAndPrint("calibration.use", {{"session", *session}}, false, [](const json& c) {
      PrintLine("the current calibration is " + c.value("session", "") + "'s again:");
      PrintCalibration(c);
    });
  };
}

// `calibration compare A [B]`: two calibrations (B the current one unless
// given) against the difference their sigmas predict; exit 4 when they
// disagree.
void AddCalibrationCompare(CLI::App* parent, Handlers& handlers) {
  auto* sub = parent->add_subcommand(
      "compare",
      "Compare a kept calibration with another or the current one (exit 4 when inconsistent)");
  struct Options {
    std::string a, b = "current";
    std::optional<double> range_m, max_factor;
  };
  auto o = std::make_shared<Options>();
  sub->add_option("A", o->a, "A kept calibration's session, sessions/NAME")->required();
  sub->add_option("B", o->b, "Another, or current")->capture_default_str();
  sub->add_option("--range", o->range_m,
                  "Metres at which projections are compared (default: quality.range_m)")
      ->check(pthead::tools::Within(1e-3, 1e6));
  sub->add_option("--max-factor", o->max_factor,
                  "The largest factor (the difference against its prediction) still consistent; "
                  "default 2")
      ->check(pthead::tools::Within(1, 100));
  handlers[sub] = [o](Client& s) {
    json params = {{"a", o->a}, {"b", o->b}};
    if (o->range_m) params["range_m"] = *o->range_m;
    if (o->max_factor) params["max_factor"] = *o->max_factor;
    int exit = 0;
    auto r = s.Call("calibration.compare", params, true, &exit);
    if (!r) return exit;
    if (s.raw()) {
      std::cout << r->dump() << "\n";
    } else {
      // Its session, or when it has none (one made offline), its date.
      auto name = [&](const json& c, const std::string& asked) {
        const std::string session = c.value("session", "");
        std::string text = session.empty() ? "made " + c.value("created", "") : session;
        if (asked == "current") text += " (the current one)";
        return text;
      };
      pthead::tools::PrintComparison(*r, name((*r)["a"], o->a), name((*r)["b"], o->b));
      std::fflush(stdout);
    }
    return pthead::tools::ComparisonExit(*r);
  };
}

void AddCalibration(CLI::App& app, Handlers& handlers) {
  auto* sub =
      app.add_subcommand("calibration", "The current calibration, and those kept before it");
  sub->allow_extras();  // an unknown command is named after the parse (CommandProblem)
  auto* show = sub->add_subcommand("show", "Print it");
  handlers[show] = [](Client& s) {
    return s.CallAndPrint("calibration.get", json::object(), false, PrintCalibration);
  };
  auto* report = sub->add_subcommand(
      "report", "Print the path of its report's page (index.html), to open in a browser");
  handlers[report] = [](Client& s) {
    return s.CallAndPrint("calibration.report", json::object(), false,
                          [](const json& r) { PrintLine(r.value("path", "")); });
  };
  AddCalibrationPlan(sub, handlers);
  AddCalibrationExport(sub, handlers);
  AddCalibrationHistory(sub, handlers);
  AddCalibrationCompare(sub, handlers);
}

void AddJob(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand("job", "A calibration or verify job");
  sub->allow_extras();  // an unknown command is named after the parse (CommandProblem)
  for (const char* verb : {"get", "cancel"}) {
    const bool get = std::string(verb) == "get";
    auto* v = sub->add_subcommand(
        verb, get ? "Its state, progress and result" : "Cancel it (the head stops, then returns)");
    auto id = std::make_shared<int>(0);
    v->add_option("ID", *id, "Job number")->required()->check(kInteger);
    handlers[v] = [id, get](Client& s) {
      return s.CallAndPrint(get ? "job.get" : "job.cancel", {{"job", *id}}, false,
                            [](const json& r) { PrintLine(r.dump(2)); });
    };
  }
}

void AddSubscribe(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand("subscribe", "Print events as JSON lines");
  struct Options {
    std::vector<std::string> topics = {"position", "job", "log"};
    int count = 0;
    double seconds = 0;
  };
  auto o = std::make_shared<Options>();
  sub->add_option("TOPICS", o->topics, "position, job, log")->capture_default_str();
  sub->add_option("--count", o->count, "Stop after this many events")->check(kPositive);
  sub->add_option("--seconds", o->seconds, "Stop after this long")->check(kPositive);
  handlers[sub] = [o](Client& s) {
    int exit = 0;
    if (!s.Call("subscribe", {{"topics", o->topics}}, false, &exit)) return exit;
    const auto end = std::chrono::steady_clock::now() +
                     std::chrono::milliseconds(static_cast<long>(o->seconds * 1000));
    for (int n = 0; o->count == 0 || n < o->count; ++n) {
      int left = -1;
      if (o->seconds > 0) {
        left = static_cast<int>(std::chrono::duration_cast<std::chrono::milliseconds>(
                                    end - std::chrono::steady_clock::now())
                                    .count());
        if (left <= 0) break;
      }
      json e;
      const std::string err = s.NextEvent(&e, left);
      if (err == "timeout") break;
      if (!err.empty()) return Client::NoDaemon(err);
      std::cout << e.dump() << std::endl;
    }
    return 0;
  };
}

void AddCall(CLI::App& app, Handlers& handlers) {
  auto* sub = app.add_subcommand("call", "Call any method with JSON params");
  auto method = std::make_shared<std::string>();
  auto params_text = std::make_shared<std::string>("{}");
  sub->add_option("METHOD", *method, "Method name")->required();
  sub->add_option("PARAMS", *params_text, "Params as a JSON object")->capture_default_str();
  handlers[sub] = [method, params_text](Client& s) {
    const json params = ParseOrDiscard(*params_text);
    if (params.is_discarded() || !params.is_object()) {
      return Client::Usage("PARAMS must be a JSON object, for example '{\"pan_deg\": 5}'");
    }
    return s.CallAndPrint(*method, params, true, [](const json& r) { PrintLine(r.dump(2)); });
  };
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
  app.add_option("-s,--socket", socket, "The daemon's socket")
      ->capture_default_str()
      ->check(kNonEmpty);
  app.add_flag("--json", raw, "Print the raw JSON replies");
  app.add_option("--timeout", timeout_s,
                 "Seconds to wait for each answer from the daemon (default 30; 120 for move, "
                 "home, capture, point, call and each step of calibrate --wait); 0 waits for "
                 "ever")
      ->check(kFinite & CLI::Range(0.0, 86400.0));

  Handlers handlers;
  AddStatus(app, handlers);
  AddMove(app, handlers);
  AddStopAndHome(app, handlers);
  AddCapture(app, handlers);
  AddCalibrate(app, handlers);
  AddVerify(app, handlers);
  AddPoint(app, handlers);
  AddCalibration(app, handlers);
  AddJob(app, handlers);
  AddSubscribe(app, handlers);
  AddCall(app, handlers);

  app.allow_extras();  // an unknown command is named below, with the list
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = app.exit(e);
    return code == 0 ? 0 : kExitUsage;
  }
  if (const std::string problem = pthead::tools::CommandProblem(app); !problem.empty()) {
    return Client::Usage(problem);
  }
  // The deepest subcommand given (calibration show, job get) has the handler.
  const CLI::App* chosen = app.get_subcommands().front();
  while (!chosen->get_subcommands().empty()) chosen = chosen->get_subcommands().front();
  Client session(socket, raw, timeout_s);
  return handlers.at(chosen)(session);
}

}  // namespace

int main(int argc, char** argv) { return pthead::tools::RunGuarded("ptheadctl", Run, argc, argv); }
