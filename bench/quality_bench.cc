// quality_bench: the verdict (docs/calibration.md, "Quality") on the shipped
// simulated head, through ptheadd at four times real speed: RUNS
// calibrations each of the paper's sequence (pinhole), 8 planned views
// (pinhole) and the paper's sequence solved with opencv5, each run from its
// own seeded start within a degree of the middle. Prints, for each kind,
// how many runs came out good, usable and poor, and the mean and worst
// corner error at 5 m and pointing error. Expected (the thresholds'
// defaults): planned good, the paper's sequence usable, opencv5 poor.
// Usage: quality_bench [--runs N (default 20)]
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <random>
#include <string>

#include "pthead/harness/daemon.h"

namespace {

using pthead::test::Daemon;
using pthead::test::json;
using pthead::test::RpcClient;
namespace fs = std::filesystem;

struct Row {
  std::string name;
  std::map<std::string, int> verdicts;
  double corner_px = 0, worst_corner_px = 0, pointing_deg = 0, worst_pointing_deg = 0;
  int runs = 0;
};

bool Collect(RpcClient& client, const json& params, int runs, Row* row) {
  for (int r = 0; r < runs; ++r) {
    std::mt19937_64 rng(2000 + static_cast<std::uint64_t>(r));
    std::uniform_real_distribution<double> offset(-1.0, 1.0);
    const double pan = offset(rng), tilt = offset(rng);
    if (!client.Call("move", {{"pan_deg", pan}, {"tilt_deg", tilt}}).contains("result")) {
      return false;
    }
    const json end = pthead::test::RunJobToEnd(client, params, std::chrono::seconds(300));
    if (end.value("state", "") != "done") {
      std::fprintf(stderr, "quality_bench: %s run %d: %s\n", row->name.c_str(), r,
                   end.dump().c_str());
      return false;
    }
    const json& q = end["result"]["quality"];
    ++row->verdicts[q.value("verdict", "?")];
    double corner = 0;
    for (const json& c : q["projection_px_at_range"]["corners"]) {
      corner = std::max(corner, c.get<double>());
    }
    const double pointing = q.value("pointing_deg", 0.0);
    row->corner_px += corner / runs;
    row->pointing_deg += pointing / runs;
    row->worst_corner_px = std::max(row->worst_corner_px, corner);
    row->worst_pointing_deg = std::max(row->worst_pointing_deg, pointing);
  }
  row->runs = runs;
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 20;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--runs" && i + 1 < argc) {
      runs = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: quality_bench [--runs N >= 1]\n");
      return 2;
    }
  }
  if (runs < 1) {
    std::fprintf(stderr, "usage: quality_bench [--runs N >= 1]\n");
    return 2;
  }
  const fs::path dir = fs::temp_directory_path() / ("quality_bench." + std::to_string(::getpid()));
  fs::create_directories(dir);
  json config = pthead::test::FastSimConfig(dir, PTHEAD_SOURCE_DIR);
  config["log_level"] = "warn";
  std::vector<Row> rows;
  {
    Daemon daemon(dir, config, std::string(PTHEAD_BIN_DIR) + "/ptheadd");
    if (!daemon.error().empty()) {
      std::fprintf(stderr, "quality_bench: %s\n", daemon.error().c_str());
      return 1;
    }
    RpcClient client(daemon.socket());
    client.Call("subscribe", {{"topics", {"job"}}});
    const std::pair<const char*, json> kinds[] = {
        {"paper, pinhole", json::object()},
        {"planned 8", {{"motions", "planned"}, {"views", 8}}},
        {"paper, opencv5", {{"model", "opencv5"}}}};
    for (const auto& [name, params] : kinds) {
      Row row;
      row.name = name;
      if (!Collect(client, params, runs, &row)) return 1;
      rows.push_back(row);
    }
  }
  fs::remove_all(dir);
  std::printf("%-16s %4s | %4s %6s %4s | %-22s | %-24s\n", "calibration", "runs", "good", "usable",
              "poor", "corner at 5 m (px) mean/worst", "pointing (deg) mean/worst");
  for (const Row& r : rows) {
    auto count = [&](const char* v) {
      const auto it = r.verdicts.find(v);
      return it == r.verdicts.end() ? 0 : it->second;
    };
    std::printf("%-16s %4d | %4d %6d %4d | %9.3f / %-9.3f          | %8.5f / %-8.5f\n",
                r.name.c_str(), r.runs, count("good"), count("usable"), count("poor"), r.corner_px,
                r.worst_corner_px, r.pointing_deg, r.worst_pointing_deg);
  }
  return 0;
}
