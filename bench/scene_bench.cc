// scene_bench: calibration without a chart, end to end on the simulated
// head's surroundings (docs/calibration.md, "Scene solver"): a 5 x 5 grid
// of views 10 degrees apart (+-20) rendered at 1280 x 960 (ku 1400, the
// shipped head's 5.8 cm offset, the mounting turned 0.5 degree), SIFT
// features matched between every two views that overlap, guided by
// the rotation through intrinsics 2% off, joined into tracks and solved
// from that start. Prints, for the near and the far surroundings and SEEDS
// seeds each, the features, tracks and errors of ku, kv, u0, v0 and the
// mounting, and the seconds each stage took; and, on the same images,
// OpenCV's rotation-only estimate of the focal length (its stitching
// pipeline, which takes the camera to turn about its own centre), with
// the RMS of both errors over the seeds.
// Last, for each surroundings, the RMS over the seeds of each error against
// the RMS of its reported sigma (honest: their ratio within 25% of 1), and
// its mean error.
// With --encoder-steps S, each view's true pan and tilt are off the angles
// its steps say by N(0, S steps) each (a real unit's error), and the solve's
// encoder prior says S; by default S is 0, as on the simulated unit, whose
// angles are its steps, and the prior says a hundredth of a step.
// With --exact-features, each track's observations are replaced by where
// the truth images the point its first view's feature sees (that ray traced
// to the surface it meets): the solve's errors without the features'.
// With --moving SHARE, that share of the surfaces slides sideways (at the
// scene's 5 cm/s), the views taken 3 s apart. --misfit-rounds N sets how
// many times the solve drops the tracks that misfit (0: none dropped).
// Usage: scene_bench [--seeds N (default 3)] [--scene near|far (default both)]
//                    [--encoder-steps S (default 0)] [--exact-features]
//                    [--moving SHARE (default 0)] [--misfit-rounds N (default 3)]
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include <algorithm>
#include <limits>
#include <opencv2/features2d.hpp>
#include <opencv2/stitching/detail/matchers.hpp>
#include <opencv2/stitching/detail/motion_estimators.hpp>

#include "pthead/calib/scene.h"
#include "pthead/sim/surroundings.h"

namespace {

using namespace pthead;
using Clock = std::chrono::steady_clock;

double Since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

struct Run {
  double opencv_f = 0;  // OpenCV's rotation-only focal length's error
  double features = 0, tracks = 0, ku = 0, kv = 0, u0 = 0, v0 = 0, mount_deg = 0, rms = 0;
  std::array<double, 4> sigma{};
  double render_s = 0, features_s = 0, match_s = 0, solve_s = 0;
  int iterations = 0;
  int misfits = 0;  // tracks the solve dropped as misfits
  bool ok = false;
};

// OpenCV's rotation-only estimate on the same images, as its stitching
// pipeline makes it (samples/cpp/stitching_detailed.cpp): SIFT features,
// BestOf2NearestMatcher (0.65 for SIFT), HomographyBasedEstimator, then
// BundleAdjusterRay (a focal length and a rotation a view; the principal
// point held at the image's centre, here the truth). The views' median
// focal length, or NaN when it fails.
double RotationOnlyFocal(const std::vector<cv::Mat>& images) {
  const double failed = std::numeric_limits<double>::quiet_NaN();
  auto sift = cv::SIFT::create(1500);
  std::vector<cv::detail::ImageFeatures> features(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    cv::detail::computeImageFeatures(sift, images[i], features[i]);
    features[i].img_idx = static_cast<int>(i);
  }
  std::vector<cv::detail::MatchesInfo> pairwise;
  cv::detail::BestOf2NearestMatcher matcher(false, 0.65F);
  matcher(features, pairwise);
  matcher.collectGarbage();
  cv::detail::HomographyBasedEstimator estimator;
  std::vector<cv::detail::CameraParams> cameras;
  if (!estimator(features, pairwise, cameras)) return failed;
  for (cv::detail::CameraParams& c : cameras) {
    cv::Mat r;
    c.R.convertTo(r, CV_32F);
    c.R = r;
  }
  cv::detail::BundleAdjusterRay adjuster;
  adjuster.setConfThresh(1.0);
  if (!adjuster(features, pairwise, cameras)) return failed;
  std::vector<double> focals;
  for (const cv::detail::CameraParams& c : cameras) focals.push_back(c.focal);
  std::nth_element(focals.begin(), focals.begin() + static_cast<long>(focals.size() / 2),
                   focals.end());
  return focals[focals.size() / 2];
}

constexpr double kStepDeg = 0.0072;

// Each track's observations moved to where `truth` images, from each view's
// camera_from_base, the point its anchor's ray meets in `scene`; a track
// whose ray meets nothing is dropped.
void MakeExact(const sim::Surroundings& scene, const calib::Intrinsics& truth,
               const std::vector<calib::Rigid>& camera_from_base, calib::SceneProblem* problem) {
  std::vector<std::vector<calib::SceneObservation>> exact;
  for (const auto& track : problem->tracks) {
    const auto point =
        sim::SeenPoint(scene, truth, camera_from_base[static_cast<size_t>(track.front().view)],
                       track.front().pixel);
    if (!point) continue;
    exact.push_back(track);
    for (calib::SceneObservation& o : exact.back()) {
      o.pixel = calib::Project(truth, camera_from_base[static_cast<size_t>(o.view)] * *point);
    }
  }
  problem->tracks = std::move(exact);
}

struct Options {
  int seeds = 3;
  double encoder_steps = 0;
  bool exact_features = false;
  double moving = 0;  // the share of the surfaces that slides, views kViewSeconds apart
  int misfit_rounds = calib::SceneSolveOptions{}.misfit_rounds;
};

// About what a 25-view calibration on the shipped head takes a view.
constexpr double kViewSeconds = 3;

Run Calibrate(const sim::Surroundings& scene, std::uint64_t seed, double start_depth_m,
              const Options& opt) {
  const calib::ImageSize size{1280, 960};
  const calib::Intrinsics truth{1400, 1400, 640, 480, 0, {}};
  const calib::Rigid camera_from_robot{
      calib::RotationFromVector(Eigen::Vector3d(calib::DegToRad(0.3), calib::DegToRad(-0.4), 0)),
      Eigen::Vector3d(0.0, 0.05, -0.03)};
  Run run;
  std::vector<cv::Mat> images;
  std::vector<calib::PanTilt> angles;
  std::vector<calib::Rigid> camera_from_base;
  sim::RenderOptions o;
  o.supersampling = 2;
  o.noise_sigma = 0.01;
  o.seed = seed * 100;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> angle_error(0, calib::DegToRad(opt.encoder_steps * kStepDeg));
  auto t0 = Clock::now();
  for (int r = -2; r <= 2; ++r) {
    for (int c = -2; c <= 2; ++c) {
      const calib::PanTilt a{calib::DegToRad(10.0 * c), calib::DegToRad(10.0 * r)};
      angles.push_back(a);
      const double pan = a.pan_rad + angle_error(rng), tilt = a.tilt_rad + angle_error(rng);
      camera_from_base.push_back(camera_from_robot * calib::BaseFromRobot(pan, tilt).Inverse());
      cv::Mat reflectance;
      const double time_s = kViewSeconds * static_cast<double>(images.size());
      if (!sim::RenderSurroundings(scene, truth, size, camera_from_base.back(), time_s, o,
                                   &reflectance)) {
        return run;
      }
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
  so.solve.encoder_sigma_rad = calib::DegToRad(std::max(opt.encoder_steps, 0.01) * kStepDeg);
  so.solve.misfit_rounds = opt.misfit_rounds;
  t0 = Clock::now();
  auto features = calib::SceneFeatures(images, so, size);
  if (!features) {
    std::fprintf(stderr, "scene_bench: %s\n", features.error().message.c_str());
    return run;
  }
  for (const auto& f : *features) run.features += static_cast<double>(f.points.size()) / 25;
  run.features_s = Since(t0);
  t0 = Clock::now();
  calib::MatchedScene matched = calib::SceneTracks(*features, angles, size, so);
  if (opt.exact_features) MakeExact(scene, truth, camera_from_base, &matched.problem);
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
  run.misfits = s->misfit_tracks;
  run.sigma = s->sigma_intrinsics;
  run.opencv_f = RotationOnlyFocal(images) - truth.ku;
  run.ok = true;
  return run;
}

}  // namespace

int main(int argc, char** argv) {
  Options opt;
  std::vector<bool> scenes = {false, true};  // far?
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const std::string next = i + 1 < argc ? argv[i + 1] : "";
    if (a == "--seeds" && !next.empty()) {
      opt.seeds = std::atoi(argv[++i]);
    } else if (a == "--scene" && (next == "near" || next == "far")) {
      scenes = {next == "far"};
      ++i;
    } else if (a == "--encoder-steps" && !next.empty()) {
      opt.encoder_steps = std::atof(argv[++i]);
      if (opt.encoder_steps < 0) opt.seeds = 0;
    } else if (a == "--exact-features") {
      opt.exact_features = true;
    } else if (a == "--misfit-rounds" && !next.empty()) {
      opt.misfit_rounds = std::atoi(argv[++i]);
      if (opt.misfit_rounds < 0) opt.seeds = 0;
    } else if (a == "--moving" && !next.empty()) {
      opt.moving = std::atof(argv[++i]);
      if (opt.moving < 0 || opt.moving > 1) opt.seeds = 0;
    } else {
      opt.seeds = 0;
      break;
    }
  }
  if (opt.seeds < 1) {
    std::fprintf(stderr,
                 "usage: scene_bench [--seeds N >= 1] [--scene near|far] [--encoder-steps S >= "
                 "0] [--exact-features] [--moving SHARE 0..1] [--misfit-rounds N >= 0]\n");
    return 2;
  }
  std::printf("%-5s %4s | %8s %6s %7s | %7s %7s %7s %7s | %-23s | %9s | %6s | %9s | %s\n", "scene",
              "seed", "features", "tracks", "misfits", "ku err", "kv err", "u0 err", "v0 err",
              "sigma ku kv u0 v0", "mount deg", "rms", "OpenCV f",
              "seconds: render, features, match, solve (iterations)");
  std::array<double, 2> ku2{}, opencv2{}, mount2{};
  // The squared errors and sigmas of ku, kv, u0, v0, summed over the seeds.
  std::array<std::array<double, 4>, 2> error2{}, sigma2{}, mean{};
  for (const bool far : scenes) {
    for (int seed = 1; seed <= opt.seeds; ++seed) {
      const auto useed = static_cast<std::uint64_t>(seed);
      const sim::Surroundings scene =
          far ? sim::FarSurroundings(useed, opt.moving) : sim::NearSurroundings(useed, opt.moving);
      const Run r = Calibrate(scene, useed, far ? 10 : 2, opt);
      if (!r.ok) return 1;
      std::printf(
          "%-5s %4d | %8.0f %6.0f %7d | %7.3f %7.3f %7.3f %7.3f | %5.3f %5.3f %5.3f %5.3f | "
          "%9.4f | %6.3f | %9.3f | %.1f, %.1f, "
          "%.1f, %.1f (%d)\n",
          far ? "far" : "near", seed, r.features, r.tracks, r.misfits, r.ku, r.kv, r.u0, r.v0,
          r.sigma[0], r.sigma[1], r.sigma[2], r.sigma[3], r.mount_deg, r.rms, r.opencv_f,
          r.render_s, r.features_s, r.match_s, r.solve_s, r.iterations);
      std::fflush(stdout);
      ku2[far] += r.ku * r.ku / opt.seeds;
      opencv2[far] += r.opencv_f * r.opencv_f / opt.seeds;
      mount2[far] += r.mount_deg * r.mount_deg / opt.seeds;
      const std::array<double, 4> errors = {r.ku, r.kv, r.u0, r.v0};
      for (size_t k = 0; k < 4; ++k) {
        error2[far][k] += errors[k] * errors[k] / opt.seeds;
        mean[far][k] += errors[k] / opt.seeds;
        sigma2[far][k] += r.sigma[k] * r.sigma[k] / opt.seeds;
      }
    }
  }
  for (const bool far : scenes) {
    std::printf("%s, %d seeds, %g encoder steps: RMS error (RMS sigma, ratio; mean error):",
                far ? "far" : "near", opt.seeds, opt.encoder_steps);
    const char* names[] = {"ku", "kv", "u0", "v0"};
    for (size_t k = 0; k < 4; ++k) {
      std::printf(" %s %.3f (%.3f, %.2f; %+.3f)", names[k], std::sqrt(error2[far][k]),
                  std::sqrt(sigma2[far][k]), std::sqrt(error2[far][k] / sigma2[far][k]),
                  mean[far][k]);
    }
    std::printf("; the mounting %.4f deg\n", std::sqrt(mount2[far]));
  }
  for (const bool far : scenes) {
    std::printf(
        "%s: RMS error of ku %.3f px, of OpenCV's rotation-only focal length %.3f px (%.0f "
        "times)\n",
        far ? "far" : "near", std::sqrt(ku2[far]), std::sqrt(opencv2[far]),
        std::sqrt(opencv2[far] / ku2[far]));
  }
  return 0;
}
