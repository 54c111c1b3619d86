// Whole-process figures (issue 15, startup): from process start to exit,
// wall and CPU time, and the shared libraries each binary loads, for
// `pthead-calibrate --version`, `ptheadd --version`, and a whole
// `pthead-calibrate solve` of the simulated head's three views (a session of
// measured points, and one of images) and of six views of 48 points
// (points6), against opencv_reference solving the same session with
// OpenCV's calibrateCamera + calibrateHandEye.
//   startup_bench [--runs N]   (default 15; the median of N runs is printed)
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace fs = std::filesystem;

namespace {

struct Timing {
  double wall_ms = 0, cpu_ms = 0;
  bool ok = false;
};

// Runs argv with its output thrown away; its wall and CPU (user + system) time.
Timing RunOnce(const std::vector<std::string>& argv) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const auto t0 = std::chrono::steady_clock::now();
  std::fflush(stdout);  // or the child flushes our buffer again
  const pid_t pid = fork();
  if (pid == 0) {
    std::freopen("/dev/null", "w", stdout);
    std::freopen("/dev/null", "w", stderr);
    execv(args[0], args.data());
    _exit(127);
  }
  int status = 0;
  rusage usage{};
  wait4(pid, &status, 0, &usage);
  Timing t;
  t.wall_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  auto ms = [](const timeval& tv) {
    return static_cast<double>(tv.tv_sec) * 1e3 + static_cast<double>(tv.tv_usec) / 1e3;
  };
  t.cpu_ms = ms(usage.ru_utime) + ms(usage.ru_stime);
  t.ok = WIFEXITED(status) && WEXITSTATUS(status) == 0;
  return t;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int Libraries(const std::string& binary) {
  FILE* p = popen(("ldd " + binary + " 2>/dev/null").c_str(), "r");
  if (p == nullptr) return -1;
  int lines = 0;
  for (int c = 0; (c = std::fgetc(p)) != EOF;) lines += c == '\n';
  pclose(p);
  return lines;
}

void Row(const std::string& what, const std::vector<std::string>& argv, int runs) {
  std::vector<double> wall, cpu;
  for (int i = 0; i < runs; ++i) {
    const Timing t = RunOnce(argv);
    if (!t.ok) {
      std::printf("| %s | failed |\n", what.c_str());
      return;
    }
    wall.push_back(t.wall_ms);
    cpu.push_back(t.cpu_ms);
  }
  std::printf("| %-44s | %8.1f | %8.1f | %4d |\n", what.c_str(), Median(wall), Median(cpu),
              Libraries(argv[0]));
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 15;
  for (int i = 1; i < argc; ++i) {
    if (std::string(argv[i]) == "--runs" && i + 1 < argc) {
      runs = std::max(1, std::atoi(argv[++i]));
    } else {
      std::cerr << "usage: startup_bench [--runs N]\n";
      return 2;
    }
  }
  const std::string bin = PTHEAD_BIN_DIR, bench = PTHEAD_BENCH_DIR;
  const fs::path dir = fs::temp_directory_path() / ("pthead-startup-" + std::to_string(getpid()));
  fs::create_directories(dir);
  // The two sessions: the shipped simulated head's images, and the same
  // head's chart as measured points.
  const std::string config = std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json";
  std::ifstream shipped(config);
  nlohmann::json points_config = nlohmann::json::parse(shipped);
  nlohmann::json grid = nlohmann::json::array();
  for (int j = 0; j < 6; ++j) {
    for (int i = 0; i < 9; ++i) grid.push_back({i * 0.025, j * 0.025, 0.0});
  }
  points_config["chart"] = {{"type", "points"}, {"points", grid}};
  std::ofstream(dir / "points.json") << points_config.dump();
  for (const auto& [name, cfg] :
       {std::pair{"images", config}, std::pair{"points", (dir / "points.json").string()}}) {
    if (!RunOnce({bin + "/pthead-synth", "--config", cfg, "--out", (dir / name).string()}).ok) {
      std::cerr << "startup_bench: pthead-synth failed for the " << name << " session\n";
      return 1;
    }
  }
  // Six views of 48 points: the points session's three and three more from
  // another start (pan 3, tilt 2 degrees), each view's first 48 points.
  if (!RunOnce({bin + "/pthead-synth", "--config", (dir / "points.json").string(), "--out",
                (dir / "points-b").string(), "--pan0", "3", "--tilt0", "2"})
           .ok) {
    std::cerr << "startup_bench: pthead-synth failed for the second points session\n";
    return 1;
  }
  {
    auto read = [&](const char* name) {
      std::ifstream in(dir / name / "session.json");
      return nlohmann::json::parse(in);
    };
    nlohmann::json six = read("points");
    for (const auto& v : read("points-b")["views"]) six["views"].push_back(v);
    for (auto& v : six["views"]) {
      for (const char* key : {"world", "image"}) {
        auto& list = v["points"][key];
        list.erase(list.begin() + 48, list.end());
      }
    }
    fs::create_directories(dir / "points6");
    std::ofstream(dir / "points6" / "session.json") << six.dump();
  }
  std::printf("median of %d runs, 2 cores\n\n", runs);
  std::printf("| %-44s | %8s | %8s | %4s |\n|---|---|---|---|\n", "process", "wall ms", "CPU ms",
              "libs");
  Row("pthead-calibrate --version", {bin + "/pthead-calibrate", "--version"}, runs);
  Row("ptheadd --version", {bin + "/ptheadd", "--version"}, runs);
  Row("ptheadctl --version", {bin + "/ptheadctl", "--version"}, runs);
  for (const char* kind : {"points", "points6", "images"}) {
    const std::string session = (dir / kind).string();
    Row(std::string("pthead-calibrate solve (") + kind + ")",
        {bin + "/pthead-calibrate", "solve", session, "-o", (dir / "out.json").string()}, runs);
    Row(std::string("opencv_reference (") + kind + ")", {bench + "/opencv_reference", session},
        runs);
    if (std::string(kind) != "images") {
      Row(std::string("opencv_points_reference (") + kind + ")",
          {bench + "/opencv_points_reference", session}, runs);
    }
  }
  fs::remove_all(dir);
  return 0;
}
