// compare_bench: cross-validation (docs/calibration.md, "Comparing
// calibrations") by Monte Carlo on the simulated head's geometry. PAIRS
// pairs of independent calibrations, each solved from its own seeded
// corner noise (0.05 px), for the paper's sequence and the six-view
// sequence; for each kind of pair, the whitened factors of the projection
// and pointing differences (mean, 5th and 95th percentile) and how many
// pairs were called consistent. Right pairs should give factors near 1
// and be consistent; a second calibration from a unit whose steps are 2%
// larger than believed, or from a camera turned 0.2 degrees or shifted 5 mm
// on its mount, should give a factor above 3.
// Then the same through ptheadd on the shipped simulated head (rendered
// images, detected corners), PAIRS pairs of the paper's sequence and of 8
// planned views, each run from its own seeded start within a degree of the
// middle, compared by calibration.compare.
// Usage: compare_bench [--pairs N (default 40)] [--no-daemon]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include <unistd.h>

#include <filesystem>
#include <random>

#include "pthead/calib/compare.h"
#include "pthead/harness/daemon.h"
#include "pthead/sim/scenarios.h"

namespace {

using namespace pthead;
using calib::Problem;
using calib::Solution;

constexpr double kNoisePx = 0.05;

struct Stats {
  std::vector<double> projection, pointing, both;
  int consistent = 0, failed = 0;
};

double Mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / static_cast<double>(v.size());
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<size_t>(p * static_cast<double>(v.size() - 1) + 0.5)];
}

// The second calibration's problem, from the first's scenario.
using Second = std::function<Problem(const sim::Scenario&, std::uint64_t seed)>;

Stats Run(const sim::Scenario& s, const Second& second, int pairs) {
  Stats out;
  for (int i = 0; i < pairs; ++i) {
    const auto seed = static_cast<std::uint64_t>(1000 + 2 * i);
    auto a = calib::Solve(sim::Observe(s, kNoisePx, seed), calib::SolveOptions{});
    auto b = calib::Solve(second(s, seed + 1), calib::SolveOptions{});
    if (!a || !b) {
      ++out.failed;
      continue;
    }
    auto c = calib::CompareCalibrations(*a, *b, s.scene.image_size, calib::CompareOptions{});
    if (!c) {
      ++out.failed;
      continue;
    }
    out.projection.push_back(c->projection.factor);
    out.pointing.push_back(c->pointing.factor);
    out.both.push_back(c->factor);
    if (c->consistent) ++out.consistent;
  }
  return out;
}

Problem Right(const sim::Scenario& s, std::uint64_t seed) {
  return sim::Observe(s, kNoisePx, seed);
}

// Views taken by a unit that steps `scale` times what its driver believes.
Second WrongStep(double scale) {
  return [scale](const sim::Scenario& s, std::uint64_t seed) {
    Problem p = sim::Observe(s, kNoisePx, seed);
    for (calib::View& v : p.views) {
      v.pan_tilt->pan_rad /= scale;
      v.pan_tilt->tilt_rad /= scale;
      v.base_from_robot = calib::BaseFromRobot(*v.pan_tilt, calib::Kinematics{});
    }
    return p;
  };
}

// Views of a camera moved on its mount by `camera_from_moved`.
Second Moved(const calib::Rigid& camera_from_moved) {
  return [camera_from_moved](const sim::Scenario& s, std::uint64_t seed) {
    sim::Scene scene = s.scene;
    scene.camera_from_robot = camera_from_moved * scene.camera_from_robot;
    const sim::Scenario moved =
        sim::PanTiltScenario(s.name, scene, sim::SimPanTiltConfig{}, s.angles);
    return sim::Observe(moved, kNoisePx, seed);
  };
}

void Print(const char* views, const char* kind, int pairs, const Stats& s) {
  std::printf(
      "%-17s %-22s %5d | %5.2f %5.2f-%-8.2f | %5.2f %5.2f-%-8.2f | %5.2f %5.2f-%-8.2f | %d%s\n",
      views, kind, pairs, Mean(s.both), Percentile(s.both, 0.05), Percentile(s.both, 0.95),
      Mean(s.projection), Percentile(s.projection, 0.05), Percentile(s.projection, 0.95),
      Mean(s.pointing), Percentile(s.pointing, 0.05), Percentile(s.pointing, 0.95), s.consistent,
      s.failed ? (" (" + std::to_string(s.failed) + " failed)").c_str() : "");
}

using test::json;

// A calibration job's result through ptheadd, from a seeded start.
json Calibrate(test::RpcClient& client, const json& params, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> offset(-1.0, 1.0);
  const double pan = offset(rng), tilt = offset(rng);
  if (!client.Call("move", {{"pan_deg", pan}, {"tilt_deg", tilt}}).contains("result")) return {};
  const json end = test::RunJobToEnd(client, params, std::chrono::seconds(300));
  return end.value("state", "") == "done" ? end["result"] : json();
}

// Right pairs through ptheadd: each pair's two calibrations in a row.
bool ThroughTheDaemon(int pairs) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("compare_bench." + std::to_string(::getpid()));
  fs::create_directories(dir);
  json config = test::FastSimConfig(dir, PTHEAD_SOURCE_DIR);
  config["log_level"] = "warn";
  bool ok = true;
  {
    test::Daemon daemon(dir, config, std::string(PTHEAD_BIN_DIR) + "/ptheadd");
    if (!daemon.error().empty()) {
      std::fprintf(stderr, "compare_bench: %s\n", daemon.error().c_str());
      ok = false;
    } else {
      test::RpcClient client(daemon.socket());
      client.Call("subscribe", {{"topics", {"job"}}});
      const std::pair<const char*, json> kinds[] = {
          {"paper, rendered", json::object()},
          {"planned 8, rendered", {{"motions", "planned"}, {"views", 8}}}};
      for (const auto& [name, params] : kinds) {
        Stats s, halves;
        for (int i = 0; i < pairs; ++i) {
          const json a = Calibrate(client, params, 3000 + 2 * static_cast<std::uint64_t>(i));
          const json b = Calibrate(client, params, 3001 + 2 * static_cast<std::uint64_t>(i));
          for (const json* r : {&a, &b}) {
            if (!r->is_object() || !(*r)["halves"].is_object()) continue;
            const json& h = (*r)["halves"];
            if (!h.contains("factor")) {
              ++halves.failed;
              continue;
            }
            halves.projection.push_back(h["projection"]["factor"]);
            halves.pointing.push_back(h["pointing"]["factor"]);
            halves.both.push_back(h["factor"]);
            if (h["consistent"]) ++halves.consistent;
          }
          const json c =
              a.is_object() && b.is_object()
                  ? client.Call("calibration.compare", {{"a", a["session"]}, {"b", b["session"]}})
                  : json();
          if (!c.contains("result")) {
            ++s.failed;
            continue;
          }
          s.projection.push_back(c["result"]["projection"]["factor"]);
          s.pointing.push_back(c["result"]["pointing"]["factor"]);
          s.both.push_back(c["result"]["factor"]);
          if (c["result"]["consistent"]) ++s.consistent;
        }
        Print(name, "right (ptheadd)", pairs, s);
        if (!halves.both.empty())
          Print(name, "its halves", static_cast<int>(halves.both.size()), halves);
      }
    }
  }
  fs::remove_all(dir);
  return ok;
}

}  // namespace

int main(int argc, char** argv) {
  int pairs = 40;
  bool daemon = true;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--no-daemon") {
      daemon = false;
    } else if (a == "--pairs" && i + 1 < argc) {
      pairs = std::atoi(argv[++i]);
    } else {
      pairs = 0;
      break;
    }
  }
  if (pairs < 1) {
    std::fprintf(stderr, "usage: compare_bench [--pairs N >= 1] [--no-daemon]\n");
    return 2;
  }
  auto turned = [](double deg) {
    return calib::Rigid{calib::RotationY(calib::DegToRad(deg)), Eigen::Vector3d::Zero()};
  };
  auto shifted = [](double m) {
    return calib::Rigid{Eigen::Matrix3d::Identity(), Eigen::Vector3d(m, 0, 0)};
  };
  const std::pair<const char*, Second> kinds[] = {{"right", Right},
                                                  {"step 2% larger", WrongStep(1.02)},
                                                  {"step 5% larger", WrongStep(1.05)},
                                                  {"step doubled", WrongStep(2.0)},
                                                  {"camera turned 0.2 deg", Moved(turned(0.2))},
                                                  {"camera turned 1 deg", Moved(turned(1.0))},
                                                  {"camera shifted 5 mm", Moved(shifted(0.005))},
                                                  {"camera shifted 20 mm", Moved(shifted(0.02))}};
  const std::pair<const char*, sim::Scenario> scenarios[] = {
      {"paper's sequence", sim::PaperScenario()}, {"six views", sim::SixViewScenario()}};
  std::printf("%-17s %-22s %5s | %-21s | %-21s | %-21s | %s\n", "views", "second calibration",
              "pairs", "factor mean p5-p95", "projection", "pointing", "consistent");
  for (const auto& [scenario_name, scenario] : scenarios) {
    for (const auto& [kind, second] : kinds) {
      Print(scenario_name, kind, pairs, Run(scenario, second, pairs));
    }
  }
  std::fflush(stdout);
  if (daemon && !ThroughTheDaemon(pairs)) return 1;
  return 0;
}
