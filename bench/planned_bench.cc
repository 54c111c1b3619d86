// planned_bench: ptheadd on the shipped simulated head (config/sim-head.json)
// at real speed, the paper's sequence against planned views
// (calibrate {"motions": "planned"}). For each sequence, over RUNS runs:
//  - honest: the spread (RMS against the ground truth) of ku, kv, u0, v0
//    and the hand-eye translation's three members, against the mean
//    predicted_stddev and the mean reported stddev (target: within 25%),
//    each run from its own seeded start within a degree of the middle;
//    with the band a right sigma's ratio falls in 9 times in 10 for as
//    many runs (0.74 to 1.25 for 20);
//  - better: the spread of ku and of the hand-eye translation against the
//    paper's sequence's (target: 10 times smaller for 8 views);
//  - fast: each run's seconds (for planned views, from the planning on)
//    against its physical minimum, the plan's motion_seconds (moves at the
//    unit's speed and acceleration, the settle, the frames, the return)
//    plus the solve (target: at most 1.3 times).
// Usage: planned_bench [--runs N (default 20)] [--settle time | time:MS | vision | vision:PX]
//                      [--only8 | --bounded] [--geometry shipped | near | far | off]
//                      [--no-ring]
// --settle time:MS is a fixed settle of MS ms, vision:PX the vision settle
// with settle_px PX (default: the config's defaults); --only8 runs the
// paper's sequence and 8 views alone, --bounded the paper's sequence and 8
// views within 3 times its time alone (N runs each); --geometry moves the chart to 0.6 m
// (near) or 1.6 m (far), or the camera 15 cm off the axes (off, the chart
// moved with it), as plan_bench does; --no-ring stills the head the moment
// a move ends (no vibration after it). A last row plans 8 views within 3 times the paper's
// sequence's mean time (max_seconds).
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "pthead/harness/daemon.h"

namespace {

using pthead::test::Daemon;
using pthead::test::json;
using pthead::test::RpcClient;
namespace fs = std::filesystem;

// The head's truth: config/sim-head.json's, camera_from_robot's
// translation as --geometry sets it.
double kTruth[7] = {1400, 1400, 640, 480, 0.0, 0.05, -0.03};
constexpr const char* kNames[7] = {"ku", "kv", "u0", "v0", "t.x", "t.y", "t.z"};

std::vector<double> Estimate(const json& c) {
  const json& in = c["intrinsics"];
  const json& t = c["camera_from_robot"]["t"];
  return {in["ku"], in["kv"], in["u0"], in["v0"], t[0], t[1], t[2]};
}

std::vector<double> Sigmas(const json& sd) {
  const json& t = sd["camera_from_robot"]["translation_m"];
  return {sd["ku"], sd["kv"], sd["u0"], sd["v0"], t[0], t[1], t[2]};
}

struct Row {
  std::string name;
  int runs = 0;
  std::vector<double> spread = std::vector<double>(7, 0.0);     // RMS error
  std::vector<double> bias = std::vector<double>(7, 0.0);       // mean error
  std::vector<double> predicted = std::vector<double>(7, 0.0);  // mean
  std::vector<double> reported = std::vector<double>(7, 0.0);   // mean
  double seconds = 0, minimum = 0, worst_ratio = 0;
  double views = 0;   // mean
  double frames = 0;  // a view, mean
};

bool Collect(RpcClient& client, const json& params, int runs, Row* row) {
  for (int r = 0; r < runs; ++r) {
    // Seeded: each run starts from its own pose within a degree of the
    // middle, so that the views differ from run to run as the image noise
    // does: the same views every run would repeat whatever error is the
    // same at a view (the corners' pixel phases, a settle's residual ring).
    std::mt19937_64 rng(1000 + static_cast<std::uint64_t>(r));
    std::uniform_real_distribution<double> offset(-1.0, 1.0);
    const double pan = offset(rng), tilt = offset(rng);
    const json moved = client.Call("move", {{"pan_deg", pan}, {"tilt_deg", tilt}});
    if (!moved.contains("result")) {
      std::fprintf(stderr, "planned_bench: move: %s\n", moved.dump().c_str());
      return false;
    }
    const json end = pthead::test::RunJobToEnd(client, params, std::chrono::seconds(120));
    if (end.value("state", "") != "done") {
      std::fprintf(stderr, "planned_bench: %s run %d: %s\n", row->name.c_str(), r,
                   end.dump().c_str());
      return false;
    }
    const json& c = end["result"];
    const std::vector<double> e = Estimate(c), s = Sigmas(c["stddev"]);
    const std::vector<double> p =
        c.contains("predicted_stddev") ? Sigmas(c["predicted_stddev"]) : std::vector<double>(7, 0);
    for (size_t i = 0; i < 7; ++i) {
      row->spread[i] += (e[i] - kTruth[i]) * (e[i] - kTruth[i]) / runs;
      row->bias[i] += (e[i] - kTruth[i]) / runs;
      row->reported[i] += s[i] / runs;
      row->predicted[i] += p[i] / runs;
    }
    const double seconds = c["seconds"];
    const double solve = c["solver"]["solve_time_s"];
    const json& motion = c.contains("plan") ? c["plan"]["motion_seconds"] : json();
    const double minimum = motion.is_number() ? motion.get<double>() + solve : 0;
    row->seconds += seconds / runs;
    const size_t views = c.contains("plan") ? c["plan"]["targets_steps"].size() : 3;
    row->views += static_cast<double>(views) / runs;
    row->frames += c.value("frames_per_view", 1.0) / runs;
    row->minimum += minimum / runs;
    if (minimum > 0) row->worst_ratio = std::max(row->worst_ratio, seconds / minimum);
  }
  for (double& v : row->spread) v = std::sqrt(v);
  row->runs = runs;
  return true;
}

void Print(const std::vector<Row>& rows) {
  std::printf("\n%-12s %4s", "sequence", "runs");
  for (const char* n : {"ku", "t (mm)"}) {
    std::printf(" | %-6s pred   rep    spread", n);
  }
  std::printf(" | views frames | seconds  minimum  ratio (worst)\n");
  for (const Row& r : rows) {
    const double tp = 1e3 * std::hypot(r.predicted[4], r.predicted[5], r.predicted[6]);
    const double tr = 1e3 * std::hypot(r.reported[4], r.reported[5], r.reported[6]);
    const double ts = 1e3 * std::hypot(r.spread[4], r.spread[5], r.spread[6]);
    std::printf("%-12s %4d |        %-6.3f %-6.3f %-6.3f |        %-6.3f %-6.3f %-6.3f",
                r.name.c_str(), r.runs, r.predicted[0], r.reported[0], r.spread[0], tp, tr, ts);
    std::printf(" | %5.1f %6.1f | %7.2f", r.views, r.frames, r.seconds);
    if (r.minimum > 0) {
      std::printf("  %7.2f  %.2f (%.2f)\n", r.minimum, r.seconds / r.minimum, r.worst_ratio);
    } else {
      std::printf("\n");
    }
  }
  std::printf(
      "\nspread / predicted, spread / reported, and the mean error / reported, each "
      "estimate:\n%-12s",
      "");
  for (const char* n : kNames) std::printf(" %11s", n);
  std::printf("\n");
  for (const Row& r : rows) {
    for (int which = 0; which < 3; ++which) {
      const std::vector<double>& by = which == 0 ? r.predicted : r.reported;
      const std::vector<double>& of = which == 2 ? r.bias : r.spread;
      if (by[0] == 0) continue;
      std::printf("%-10s %-4s", r.name.c_str(), which == 0 ? "prd" : which == 1 ? "rep" : "bias");
      for (size_t i = 0; i < 7; ++i) std::printf(" %11.2f", of[i] / by[i]);
      std::printf("\n");
    }
  }
  // A spread over n runs is itself uncertain: n (spread / sigma)^2 is
  // chi-square with n degrees of freedom when the sigma is right (and the
  // estimates unbiased). Its 5% and 95% points, by Wilson and Hilferty's
  // cube-root approximation (within 1% from 10 degrees of freedom on).
  std::printf("\nspread / sigma when the sigma is right, 9 times in 10:");
  for (const Row& r : rows) {
    if (r.runs < 2) continue;
    const double n = r.runs, c = 2 / (9 * n);
    auto point = [&](double z) { return std::sqrt(std::pow(1 - c + z * std::sqrt(c), 3)); };
    std::printf(" %s (%d runs) %.2f to %.2f;", r.name.c_str(), r.runs, point(-1.645), point(1.645));
  }
  std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 20;
  std::string settle = "time", geometry = "shipped";
  bool all = true, bounded_only = false, ring = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--runs" && i + 1 < argc) {
      runs = std::atoi(argv[++i]);
    } else if (a == "--settle" && i + 1 < argc) {
      settle = argv[++i];
    } else if (a == "--geometry" && i + 1 < argc) {
      geometry = argv[++i];
    } else if (a == "--only8") {
      all = false;
    } else if (a == "--bounded") {
      bounded_only = true;
    } else if (a == "--no-ring") {
      ring = false;
    } else {
      runs = 0;  // usage
    }
  }
  const bool fixed_ms = settle.rfind("time:", 0) == 0;
  const bool vision_px = settle.rfind("vision:", 0) == 0;
  const int settle_ms = fixed_ms ? std::atoi(settle.c_str() + 5) : 0;
  const double settle_px = vision_px ? std::atof(settle.c_str() + 7) : 0;
  const bool known_geometry =
      geometry == "shipped" || geometry == "near" || geometry == "far" || geometry == "off";
  if (runs < 2 || !known_geometry ||
      (settle != "time" && settle != "vision" && !(fixed_ms && settle_ms > 0) &&
       !(vision_px && settle_px > 0))) {
    std::fprintf(stderr,
                 "usage: planned_bench [--runs N >= 2] [--settle time|time:MS|vision|vision:PX] "
                 "[--only8 | --bounded] [--geometry shipped|near|far|off] [--no-ring]\n");
    return 2;
  }
  const fs::path dir = fs::temp_directory_path() / ("planned_bench." + std::to_string(::getpid()));
  fs::create_directories(dir);
  json config = pthead::test::SimConfig(dir, PTHEAD_SOURCE_DIR);
  config["log_level"] = "warn";
  if (settle == "vision") config["sequence"] = {{"settle", "vision"}};
  if (fixed_ms) config["sequence"] = {{"settle_ms", settle_ms}};
  if (vision_px) config["sequence"] = {{"settle", "vision"}, {"settle_px", settle_px}};
  json& sim = config["sim"];
  if (!ring) sim["pan_tilt"]["settle_amplitude_deg"] = 0;
  if (geometry == "near") sim["base_from_world"]["t"] = {-0.1, -0.07, 0.6};
  if (geometry == "far") sim["base_from_world"]["t"] = {-0.1, -0.07, 1.6};
  if (geometry == "off") {
    // The chart moved with the camera, so that view 0 sees it as the
    // shipped head does: only the lever arm of the axes differs.
    sim["camera_from_robot"]["t"] = {0.05, 0.15, -0.1};
    sim["base_from_world"]["t"] = {-0.15, -0.17, 1.07};
    kTruth[4] = 0.05;
    kTruth[5] = 0.15;
    kTruth[6] = -0.1;
  }
  std::vector<Row> rows;
  {
    Daemon daemon(dir, config, std::string(PTHEAD_BIN_DIR) + "/ptheadd");
    if (!daemon.error().empty()) {
      std::fprintf(stderr, "planned_bench: %s\n", daemon.error().c_str());
      return 1;
    }
    RpcClient client(daemon.socket());
    client.Call("subscribe", {{"topics", {"job"}}});
    std::printf("planned_bench: the simulated head (%s) at real speed, settle %s, %d runs\n",
                geometry.c_str(), settle.c_str(), runs);
    Row paper{"paper"};
    if (!Collect(client, json::object(), runs, &paper)) return 1;
    rows.push_back(paper);
    for (int views : {3, 8, 12}) {
      if ((!all && views != 8) || bounded_only) continue;
      Row planned{"planned " + std::to_string(views)};
      const int n = views == 8 ? runs : std::max(2, runs / 4);
      if (!Collect(client, {{"motions", "planned"}, {"views", views}}, n, &planned)) return 1;
      rows.push_back(planned);
    }
    const double bound = 3 * rows[0].seconds;
    Row bounded{"8 in 3x"};
    if (!Collect(client, {{"motions", "planned"}, {"views", 8}, {"max_seconds", bound}},
                 bounded_only ? runs : std::max(2, runs / 2), &bounded)) {
      return 1;
    }
    rows.push_back(bounded);
    std::printf("8 in 3x: planned within max_seconds %.2f, 3 times the paper's mean\n", bound);
    (void)daemon.Terminate();
  }
  Print(rows);
  auto t = [](const Row& r) { return std::hypot(r.spread[4], r.spread[5], r.spread[6]); };
  if (!bounded_only) {
    const Row& eight = rows[all ? 2 : 1];
    std::printf("\nku: paper / planned 8 = %.1f; t: %.1f\n", rows[0].spread[0] / eight.spread[0],
                t(rows[0]) / t(eight));
  }
  std::printf("ku: paper / 8 in 3x = %.1f; t: %.1f\n", rows[0].spread[0] / rows.back().spread[0],
              t(rows[0]) / t(rows.back()));
  fs::remove_all(dir);
  return 0;
}
