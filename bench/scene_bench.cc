// scene_bench: calibration without a chart, end to end on the simulated
// head's surroundings (docs/calibration.md, "Scene solver"): a 5 x 5 grid
// of views 10 degrees apart (+-20) rendered at 1280 x 960 (ku 1400, the
// shipped head's 5.8 cm offset, the mounting turned 0.5 degree), SIFT
// features matched between every two views that overlap, guided by
// the rotation through intrinsics 2% off, joined into tracks and solved
// from that start. Prints, for the near and the far surroundings and SEEDS
// seeds each, the features, tracks and errors of ku, kv, u0, v0 and the
// mounting, and the seconds each stage took.
// Usage: scene_bench [--seeds N (default 3)]
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "pthead/calib/scene.h"
#include "pthead/sim/surroundings.h"

namespace {

using namespace pthead;
using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

struct Run {
  double features = 0, tracks = 0, ku = 0, kv = 0, u0 = 0, v0 = 0, mount_deg = 0, rms = 0;
  std::array<double, 4> sigma{};
  double render_s = 0, features_s = 0, match_s = 0, solve_s = 0;
  int iterations = 0;
  bool ok = false;
};

Run Calibrate(const sim::Surroundings& scene, std::uint64_t seed, double start_depth_m) {
  const calib::ImageSize size{1280, 960};
  const calib::Intrinsics truth{1400, 1400, 640, 480, 0, {}};
  const calib::Rigid camera_from_robot{
      calib::RotationFromVector(Eigen::Vector3d(calib::DegToRad(0.3), calib::DegToRad(-0.4), 0)),
      Eigen::Vector3d(0.0, 0.05, -0.03)};
  Run run;
  std::vector<cv::Mat> images;
  std::vector<calib::PanTilt> angles;
  sim::RenderOptions o;
  o.supersampling = 2;
  o.noise_sigma = 0.01;
  o.seed = seed * 100;
  auto t0 = Clock::now();
  for (int r = -2; r <= 2; ++r) {
    for (int c = -2; c <= 2; ++c) {
      const calib::PanTilt a{calib::DegToRad(10.0 * c), calib::DegToRad(10.0 * r)};
      angles.push_back(a);
      cv::Mat reflectance;
      if (!sim::RenderSurroundings(
              scene, truth, size,
              camera_from_robot * calib::BaseFromRobot(a.pan_rad, a.tilt_rad).Inverse(), 0, o,
              &reflectance))
        return run;
      ++o.seed;
      auto image = sim::Expose(reflectance, o);
      if (!image) return run;
      images.push_back(*image);
    }
  }
  run.render_s = Since(t0);
  calib::SceneOptions so;
  so.solve.start = truth;
  so.solve.start.ku *= 1.02;
  so.solve.start.kv *= 1.02;
  so.solve.camera_from_robot = {Eigen::Matrix3d::Identity(), camera_from_robot.t};
  so.solve.offset_m = camera_from_robot.t.norm();
  so.solve.start_depth_m = start_depth_m;
  t0 = Clock::now();
  auto features = calib::SceneFeatures(images, so, size);
  if (!features) {
    std::fprintf(stderr, "scene_bench: %s\n", features.error().message.c_str());
    return run;
  }
  for (const auto& f : *features) run.features += static_cast<double>(f.points.size()) / 25;
  run.features_s = Since(t0);
  t0 = Clock::now();
  const calib::MatchedScene matched = calib::SceneTracks(*features, angles, size, so);
  run.tracks = static_cast<double>(matched.problem.tracks.size());
  run.match_s = Since(t0);
  t0 = Clock::now();
  auto s = calib::SolveScene(matched.problem, so.solve);
  run.solve_s = Since(t0);
  if (!s) {
    std::fprintf(stderr, "scene_bench: %s\n", s.error().message.c_str());
    return run;
  }
  run.ku = s->intrinsics.ku - truth.ku;
  run.kv = s->intrinsics.kv - truth.kv;
  run.u0 = s->intrinsics.u0 - truth.u0;
  run.v0 = s->intrinsics.v0 - truth.v0;
  run.mount_deg = calib::RadToDeg(
      calib::RotationAngle(s->camera_from_robot.R * camera_from_robot.R.transpose()));
  run.rms = s->rms_px;
  run.iterations = s->iterations;
  run.sigma = s->sigma_intrinsics;
  run.ok = true;
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  int seeds = 3;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--seeds" && i + 1 < argc) {
      seeds = std::atoi(argv[++i]);
    } else {
      seeds = 0;
      break;
    }
  }
  if (seeds < 1) {
    std::fprintf(stderr, "usage: scene_bench [--seeds N >= 1]\n");
    return 2;
  }
  std::printf("%-5s %4s | %8s %6s | %7s %7s %7s %7s | %-23s | %9s | %6s | %s\n", "scene", "seed",
              "features", "tracks", "ku err", "kv err", "u0 err", "v0 err", "sigma ku kv u0 v0",
              "mount deg", "rms", "seconds: render, features, match, solve (iterations)");
  for (const bool far : {false, true}) {
    for (int seed = 1; seed <= seeds; ++seed) {
      const auto useed = static_cast<std::uint64_t>(seed);
      const sim::Surroundings scene =
          far ? sim::FarSurroundings(useed) : sim::NearSurroundings(useed);
      const Run r = Calibrate(scene, useed, far ? 10 : 2);
      if (!r.ok) return 1;
      std::printf(
          "%-5s %4d | %8.0f %6.0f | %7.3f %7.3f %7.3f %7.3f | %5.3f %5.3f %5.3f %5.3f | "
          "%9.4f | %6.3f | %.1f, %.1f, "
          "%.1f, %.1f (%d)\n",
          far ? "far" : "near", seed, r.features, r.tracks, r.ku, r.kv, r.u0, r.v0, r.sigma[0],
          r.sigma[1], r.sigma[2], r.sigma[3], r.mount_deg, r.rms, r.render_s, r.features_s,
          r.match_s, r.solve_s, r.iterations);
      std::fflush(stdout);
    }
  }
  return 0;
}
