// scene_check_bench: the check without a chart (calib/scene_check.h,
// docs/calibration.md "Checking without a chart") over seeds, on renders
// of the simulated head's near surroundings at 1280 x 960 (ku 1400, the
// shipped head's 5.8 cm offset): a reference at a 2 x 2 grid over +-10
// degrees, then a check at the same poses, each visit off by 0.18 step
// (one sigma, each axis: the two visits a quarter step apart, the check's
// default pan_tilt.repeat_sigma_steps), with nothing changed, with the
// camera turned 0.05 degree on its mount (about a random axis), and with
// ku and kv 0.5% more (a refocus). Prints, for each case, how often the
// verdict says changed, the factors, and the estimated change against the
// truth with its sigma.
// Usage: scene_check_bench [--seeds N (default 20)]
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "pthead/calib/detect.h"
#include "pthead/calib/features.h"
#include "pthead/calib/pointing.h"
#include "pthead/calib/scene_check.h"
#include "pthead/sim/surroundings.h"

namespace {

using namespace pthead;

const calib::ImageSize kSize{1280, 960};
constexpr double kStepDeg = 0.0072;

struct Camera {
  calib::Intrinsics k{1400, 1400, 640, 480, 0, {}};
  calib::Rigid camera_from_robot{
      calib::RotationFromVector(Eigen::Vector3d(calib::DegToRad(0.3), calib::DegToRad(-0.4), 0)),
      Eigen::Vector3d(0.0, 0.05, -0.03)};
};

std::vector<calib::PanTilt> Poses() {
  std::vector<calib::PanTilt> out;
  for (const double t : {-10.0, 10.0}) {
    for (const double p : {-10.0, 10.0}) out.push_back({calib::DegToRad(p), calib::DegToRad(t)});
  }
  return out;
}

// The features of each pose's render, each pose off by `repeat` (radians,
// pan and tilt).
std::vector<calib::ViewFeatures> Seen(const sim::Surroundings& scene, const Camera& camera,
                                      const std::vector<std::array<double, 2>>& repeat,
                                      std::uint64_t noise_seed) {
  std::vector<calib::ViewFeatures> out;
  sim::RenderOptions o;
  o.supersampling = 2;
  o.noise_sigma = 0.01;
  o.seed = noise_seed;
  const std::vector<calib::PanTilt> poses = Poses();
  for (size_t i = 0; i < poses.size(); ++i) {
    const calib::PanTilt a{poses[i].pan_rad + repeat[i][0], poses[i].tilt_rad + repeat[i][1]};
    cv::Mat reflectance;
    if (!sim::RenderSurroundings(
            scene, camera.k, kSize,
            camera.camera_from_robot * calib::BaseFromRobot(a.pan_rad, a.tilt_rad).Inverse(), 0, o,
            &reflectance)) {
      std::exit(1);
    }
    ++o.seed;
    auto image = sim::Expose(reflectance, o);
    if (!image) std::exit(1);
    auto f = calib::DetectFeatures(calib::ToGrey8(*image), calib::FeatureOptions{});
    if (!f) std::exit(1);
    out.push_back(std::move(*f));
  }
  return out;
}

struct Case {
  const char* name;
  int changed = 0;
  double factor = 0, change_factor = 0;
  double ku_err2 = 0, turn_err2 = 0, ku_sigma = 0, turn_sigma = 0;
  int runs = 0;
};

}  // namespace

int main(int argc, char** argv) {
  int seeds = 20;
  if (argc == 3 && std::string(argv[1]) == "--seeds") seeds = std::atoi(argv[2]);
  if ((argc != 1 && argc != 3) || seeds < 1) {
    std::fprintf(stderr, "usage: scene_check_bench [--seeds N >= 1]\n");
    return 2;
  }
  std::array<Case, 3> cases{Case{"nothing changed"}, Case{"turned 0.05 deg"}, Case{"ku, kv +0.5%"}};
  const Camera calibrated;
  calib::Calibration calibration;
  calibration.intrinsics = calibrated.k;
  calibration.camera_from_robot = calibrated.camera_from_robot;
  for (int seed = 1; seed <= seeds; ++seed) {
    const auto useed = static_cast<std::uint64_t>(seed);
    const sim::Surroundings scene = sim::NearSurroundings(useed);
    std::mt19937_64 rng(useed);
    std::normal_distribution<double> repeat(0, calib::DegToRad(0.25 / std::sqrt(2.0) * kStepDeg)),
        n(0, 1);
    auto draw = [&] {
      std::vector<std::array<double, 2>> r;
      for (int i = 0; i < 4; ++i) r.push_back({repeat(rng), repeat(rng)});
      return r;
    };
    const std::vector<calib::ViewFeatures> reference =
        Seen(scene, calibrated, draw(), 1000 * useed);
    for (size_t c = 0; c < cases.size(); ++c) {
      Camera now = calibrated;
      Eigen::Vector3d turn = Eigen::Vector3d::Zero();
      if (c == 1) {
        turn = calib::DegToRad(0.05) * Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
        // Turned about its own centre: camera_from_robot' = dR camera_from_robot.
        now.camera_from_robot =
            calib::Rigid{calib::RotationFromVector(turn), Eigen::Vector3d::Zero()} *
            calibrated.camera_from_robot;
      } else if (c == 2) {
        now.k.ku *= 1.005;
        now.k.kv *= 1.005;
      }
      const std::vector<calib::ViewFeatures> seen =
          Seen(scene, now, draw(), 1000 * useed + 100 * (c + 1));
      std::vector<calib::SceneCheckPose> poses;
      for (size_t i = 0; i < seen.size(); ++i) {
        calib::SceneCheckPose pose{Poses()[i], {}, {}};
        for (const calib::FeatureMatch& m : calib::MatchFeatures(
                 reference[i], seen[i], [](const Eigen::Vector2d& q) { return q; },
                 calib::FeatureOptions{})) {
          pose.reference.push_back(reference[i].points[static_cast<size_t>(m.a)]);
          pose.now.push_back(seen[i].points[static_cast<size_t>(m.b)]);
        }
        poses.push_back(std::move(pose));
      }
      calib::SceneCheckOptions options;
      options.repeat_sigma_rad = calib::DegToRad(0.25 * kStepDeg);
      auto check = calib::CheckScene(calibration, poses, options);
      if (!check) {
        std::fprintf(stderr, "scene_check_bench: %s\n", check.error().message.c_str());
        return 1;
      }
      Case& k = cases[c];
      k.runs++;
      k.changed += check->ok ? 0 : 1;
      k.factor += check->factor;
      k.change_factor += check->change_factor;
      const double ku_truth = c == 2 ? 0.005 * calibrated.k.ku : 0.0;
      k.ku_err2 += std::pow(check->change(0) - ku_truth, 2);
      k.ku_sigma += check->sigma(0);
      k.turn_err2 += (check->change.tail<3>() - turn).squaredNorm() / 3;
      k.turn_sigma += check->sigma.tail<3>().mean();
      std::printf(
          "seed %2d %-16s %s factor %.3f change factor %7.2f  dku %+.3f +- %.3f  turn "
          "(%+.4f %+.4f %+.4f) deg, truth (%+.4f %+.4f %+.4f)\n",
          seed, k.name, check->ok ? "ok     " : "changed", check->factor, check->change_factor,
          check->change(0), check->sigma(0), calib::RadToDeg(check->change(4)),
          calib::RadToDeg(check->change(5)), calib::RadToDeg(check->change(6)),
          calib::RadToDeg(turn(0)), calib::RadToDeg(turn(1)), calib::RadToDeg(turn(2)));
      std::fflush(stdout);
    }
  }
  std::printf("\n%-16s | %-8s | %6s | %13s | %-24s | %s\n", "case", "changed", "factor",
              "change factor", "ku's change: RMS error", "turn: RMS error (deg)");
  for (const Case& k : cases) {
    const double r = k.runs;
    std::printf(
        "%-16s | %2d of %2d | %6.3f | %13.2f | %.3f px (sigma %.3f)    | %.5f (sigma %.5f)\n",
        k.name, k.changed, k.runs, k.factor / r, k.change_factor / r, std::sqrt(k.ku_err2 / r),
        k.ku_sigma / r, calib::RadToDeg(std::sqrt(k.turn_err2 / r)),
        calib::RadToDeg(k.turn_sigma / r));
  }
  return 0;
}
