// Real axes: the ideal and the `axes` kinematics (conventions.md) on
// simulated heads built to a tolerance. Prints, with no pass/fail:
//  1. the Cramer-Rao bound of each model on an ideal head, and their ratio
//     (what estimating the skew and offset costs where there is none);
//  2. the table of issue 14: rendered and detected images of the paper's
//     sequence and of six wider views, on three heads, solved with each
//     model: errors against the ground truth beside the reported sigmas;
//  3. whether the solver's start for the skew and offset (zero) matters:
//     LM from zero against LM from the true skew and offset;
//  4. a Monte Carlo check of the reported sigmas on the skewed head.
//
//   axes_bench [--runs N] [--sigma PX]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "pthead/calib/detect.h"
#include "pthead/calib/solver.h"
#include "pthead/sim/scenarios.h"

using namespace pthead;
using calib::KinematicsModel;

namespace {

struct Head {
  std::string name;
  sim::SimPanTiltConfig config;
};

std::vector<Head> Heads() {
  Head ideal{"ideal", {}};
  Head skew{"axis_skew_deg 0.1", {}};
  skew.config.axis_skew_deg = 0.1;
  Head both{"skew 0.3, offset [0, 0.02, 0.01]", {}};
  both.config.axis_skew_deg = 0.3;
  both.config.tilt_axis_offset_m = Eigen::Vector3d(0, 0.02, 0.01);
  return {ideal, skew, both};
}

struct Sequence {
  std::string name;
  std::vector<calib::PanTilt> angles;
};

std::vector<Sequence> Sequences() {
  return {{"paper (3 views)", sim::PaperAngles(0, 0, 5, 0.0072)},
          {"six views, +-8 deg", sim::SixViewAngles()}};
}

calib::SolveOptions With(KinematicsModel model) {
  calib::SolveOptions o;
  o.kinematics = model;
  return o;
}

double TranslationError(const calib::Calibration& a, const calib::Calibration& b) {
  return (a.camera_from_robot.t - b.camera_from_robot.t).norm();
}

// The views rendered as the shipped simulated head renders them
// (config/sim-head.json) and detected: what a daemon run sees.
Result<calib::Problem> Rendered(const sim::Scenario& s, std::uint64_t seed) {
  sim::RenderOptions ro;
  ro.noise_sigma = 0.02;
  calib::Problem p;
  p.image_size = s.scene.image_size;
  for (size_t k = 0; k < s.poses.size(); ++k) {
    ro.seed = seed * 100 + k;
    auto img = sim::Render(s.scene, s.scene.CameraFromWorld(s.poses[k]), ro);
    if (!img) return img.error();
    auto corners = calib::DetectChessboard(*img, s.scene.chart.cols, s.scene.chart.rows);
    if (!corners) return corners.error();
    calib::View v;
    v.pan_tilt = s.angles[k];
    v.base_from_robot = calib::BaseFromRobot(s.angles[k].pan_rad, s.angles[k].tilt_rad);
    v.world = s.scene.chart.WorldPoints();
    v.image = *corners;
    p.views.push_back(v);
  }
  return p;
}

// Every sigma a calibration reports (intrinsics, both rigid transforms per
// axis), for the largest ratio between the models.
std::vector<double> AllSigmas(const calib::Uncertainty& u) {
  std::vector<double> all(u.intrinsics.begin(), u.intrinsics.begin() + 4);
  for (const Eigen::Vector3d* v :
       {&u.camera_from_robot_rotation_deg, &u.camera_from_robot_translation_m,
        &u.camera_from_world_rotation_deg, &u.camera_from_world_translation_m}) {
    all.insert(all.end(), v->data(), v->data() + 3);
  }
  return all;
}

void Bound(double sigma) {
  std::printf(
      "\n1. Cramer-Rao bound on an ideal head, %.3f px on u and v: one sigma of each "
      "estimate\n",
      sigma);
  std::printf("  %-20s %-6s %8s %8s %8s %8s %9s %9s %9s %9s %9s %9s %9s %9s\n", "sequence", "model",
              "ku", "kv", "u0", "v0", "X rx deg", "X ry deg", "X rz deg", "X tx mm", "X ty mm",
              "X tz mm", "skew deg", "offset mm");
  for (const auto& seq : Sequences()) {
    const sim::Scenario s = sim::PanTiltScenario(seq.name, sim::Scene{}, {}, seq.angles);
    std::vector<double> row[2], every[2];
    for (int m = 0; m < 2; ++m) {
      calib::SolveOptions o = With(m == 0 ? KinematicsModel::kIdeal : KinematicsModel::kAxes);
      o.image_sigma_px = sigma;
      o.check_pose_fit = false;
      auto crb = calib::Refine(sim::Observe(s, 0.0, 1), sim::TruthOf(s), o);
      if (!crb) {
        std::printf("  %-20s %s: %s\n", seq.name.c_str(), m == 0 ? "ideal" : "axes",
                    crb.error().message.c_str());
        continue;
      }
      const auto& u = crb->stddev;
      every[m] = AllSigmas(u);
      row[m] = {u.intrinsics[calib::kKu],
                u.intrinsics[calib::kKv],
                u.intrinsics[calib::kU0],
                u.intrinsics[calib::kV0],
                u.camera_from_robot_rotation_deg.x(),
                u.camera_from_robot_rotation_deg.y(),
                u.camera_from_robot_rotation_deg.z(),
                u.camera_from_robot_translation_m.x() * 1e3,
                u.camera_from_robot_translation_m.y() * 1e3,
                u.camera_from_robot_translation_m.z() * 1e3,
                u.axis_skew_deg,
                u.axis_offset_m * 1e3};
      std::printf("  %-20s %-6s", seq.name.c_str(), m == 0 ? "ideal" : "axes");
      for (size_t i = 0; i < row[m].size(); ++i) {
        if (m == 0 && i >= 10) {
          std::printf(" %9s", "-");
        } else {
          std::printf(i >= 4 ? " %9.4f" : " %8.3f", row[m][i]);
        }
      }
      std::printf("\n");
    }
    if (row[0].empty() || row[1].empty()) continue;
    std::printf("  %-20s %-6s", "", "ratio");
    for (size_t i = 0; i < 10; ++i)
      std::printf(i >= 4 ? " %9.3f" : " %8.3f", row[1][i] / row[0][i]);
    static const char* kNames[] = {"ku",      "kv",    "u0",    "v0",    "X rot x", "X rot y",
                                   "X rot z", "X t x", "X t y", "X t z", "W rot x", "W rot y",
                                   "W rot z", "W t x", "W t y", "W t z"};
    size_t largest = 0;
    for (size_t i = 0; i < every[0].size(); ++i) {
      if (every[1][i] / every[0][i] > every[1][largest] / every[0][largest]) largest = i;
    }
    std::printf("\n  %-27s largest ratio of all 16 sigmas (W: camera_from_world): %.3f, %s\n", "",
                every[1][largest] / every[0][largest], kNames[largest]);
  }
}

struct Tally {
  double rms = 0, ku_err = 0, ku_err2 = 0, ku_sigma = 0, t_err2 = 0, t_sigma = 0;
  double skew = 0, skew_sigma = 0, offset = 0, offset_sigma = 0, skew_err2 = 0, offset_err2 = 0;
  int runs = 0, warned = 0, failed = 0;
  std::string warning;
};

void Table(int runs) {
  std::printf(
      "\n2. Rendered and detected images (noise_sigma 0.02, as config/sim-head.json), %d seeds "
      "each:\n   mean RMS; the mean and RMS error of ku, the RMS error of the hand-eye "
      "translation, with "
      "the mean reported sigma; the skew and offset found (mean, RMS error, mean sigma) against "
      "the model's truth\n",
      runs);
  std::printf("  %-32s %-19s %-6s %7s %22s %17s %24s %19s %6s\n", "head", "sequence", "model",
              "RMS px", "ku bias, err (sigma)", "X t mm (sigma)", "skew deg, err (sigma)",
              "offset mm, err (sigma)", "warned");
  for (const auto& head : Heads()) {
    const sim::ModelAxes truth_axes = sim::ModelAxesOf(head.config);
    for (const auto& seq : Sequences()) {
      const sim::Scenario s = sim::PanTiltScenario(seq.name, sim::Scene{}, head.config, seq.angles);
      const calib::Calibration truth = sim::TruthOf(s);
      Tally tally[2];
      for (int r = 0; r < runs; ++r) {
        auto p = Rendered(s, static_cast<std::uint64_t>(r + 1));
        if (!p) {
          std::printf("  %s: %s\n", head.name.c_str(), p.error().message.c_str());
          continue;
        }
        for (int m = 0; m < 2; ++m) {
          Tally& t = tally[m];
          auto sol =
              calib::Solve(*p, With(m == 0 ? KinematicsModel::kIdeal : KinematicsModel::kAxes));
          if (!sol) {
            ++t.failed;
            continue;
          }
          ++t.runs;
          t.rms += sol->report.rms_px;
          const double dku = sol->calibration.intrinsics.ku - truth.intrinsics.ku;
          t.ku_err += dku;
          t.ku_err2 += dku * dku;
          t.ku_sigma += sol->stddev.intrinsics[calib::kKu];
          const double dt = TranslationError(sol->calibration, truth) * 1e3;
          t.t_err2 += dt * dt;
          t.t_sigma += sol->stddev.camera_from_robot_translation_m.norm() * 1e3;
          t.skew += calib::RadToDeg(sol->calibration.kinematics.axis_skew_rad);
          t.skew_err2 += std::pow(calib::RadToDeg(sol->calibration.kinematics.axis_skew_rad -
                                                  truth.kinematics.axis_skew_rad),
                                  2);
          t.offset_err2 += std::pow(
              (sol->calibration.kinematics.axis_offset_m - truth.kinematics.axis_offset_m) * 1e3,
              2);
          t.skew_sigma += sol->stddev.axis_skew_deg;
          t.offset += sol->calibration.kinematics.axis_offset_m * 1e3;
          t.offset_sigma += sol->stddev.axis_offset_m * 1e3;
          if (!sol->report.warnings.empty()) {
            ++t.warned;
            t.warning = sol->report.warnings.front();
          }
        }
      }
      for (int m = 0; m < 2; ++m) {
        const Tally& t = tally[m];
        if (t.runs == 0) continue;
        const double n = t.runs;
        char ku[48], tr[32], sk[48], off[48];
        std::snprintf(ku, sizeof ku, "%+.1f %.1f (%.1f)", t.ku_err / n, std::sqrt(t.ku_err2 / n),
                      t.ku_sigma / n);
        std::snprintf(tr, sizeof tr, "%.2f (%.2f)", std::sqrt(t.t_err2 / n), t.t_sigma / n);
        if (m == 1) {
          std::snprintf(sk, sizeof sk, "%.4f %.4f (%.4f)", t.skew / n, std::sqrt(t.skew_err2 / n),
                        t.skew_sigma / n);
          std::snprintf(off, sizeof off, "%.2f %.2f (%.2f)", t.offset / n,
                        std::sqrt(t.offset_err2 / n), t.offset_sigma / n);
        } else {
          std::snprintf(sk, sizeof sk, "-");
          std::snprintf(off, sizeof off, "-");
        }
        std::printf("  %-32s %-19s %-6s %7.3f %22s %17s %24s %19s %3d/%-2d\n",
                    m == 0 ? head.name.c_str() : "", seq.name.c_str(), m == 0 ? "ideal" : "axes",
                    t.rms / n, ku, tr, sk, off, t.warned, t.runs);
        if (t.failed > 0) std::printf("      (%d solves failed)\n", t.failed);
      }
      std::printf("  %-32s %-19s truth: skew %.4f deg, offset %.2f mm\n", "", "",
                  calib::RadToDeg(truth_axes.kinematics.axis_skew_rad),
                  truth_axes.kinematics.axis_offset_m * 1e3);
      if (!tally[0].warning.empty()) {
        std::printf("      ideal model warns: %.150s...\n", tally[0].warning.c_str());
      }
    }
  }
}

// LM from the closed form with the skew and offset at zero, against the same
// with them at their true values: the best start any estimate could give.
void Start(double sigma) {
  std::printf(
      "\n3. The start of the skew and offset, paper sequence, points with %.3f px noise: LM "
      "from zero against LM from the truth\n",
      sigma);
  std::printf("  %-34s %12s %12s %16s %16s\n", "head", "iters zero", "iters truth", "RMS diff px",
              "ku diff px");
  std::vector<Head> heads = Heads();
  Head large{"skew 2, offset [0, 0, 0.05]", {}};
  large.config.axis_skew_deg = 2;
  large.config.tilt_axis_offset_m = Eigen::Vector3d(0, 0, 0.05);
  heads.push_back(large);
  for (const auto& head : heads) {
    const sim::Scenario s =
        sim::PanTiltScenario("paper", sim::Scene{}, head.config, sim::PaperAngles(0, 0, 5, 0.0072));
    const calib::Problem p = sim::Observe(s, sigma, 7);
    const calib::SolveOptions o = With(KinematicsModel::kAxes);
    auto zero = calib::Solve(p, o);
    if (!zero) {
      std::printf("  %-34s %s\n", head.name.c_str(), zero.error().message.c_str());
      continue;
    }
    calib::Calibration start = zero->initial;
    start.kinematics = s.kinematics;
    auto from_truth = calib::Refine(p, start, o);
    if (!from_truth) continue;
    std::printf("  %-34s %12d %12d %16.2e %16.2e\n", head.name.c_str(), zero->report.iterations,
                from_truth->report.iterations, zero->report.rms_px - from_truth->report.rms_px,
                zero->calibration.intrinsics.ku - from_truth->calibration.intrinsics.ku);
  }
}

void MonteCarlo(int runs, double sigma) {
  std::printf(
      "\n4. Monte Carlo on points, %d runs, %.3f px: spread of each estimate against the "
      "truth / mean reported sigma (1 is honest)\n",
      runs, sigma);
  const Head head = Heads()[2];
  for (const auto& seq : Sequences()) {
    const sim::Scenario s = sim::PanTiltScenario(seq.name, sim::Scene{}, head.config, seq.angles);
    const calib::Calibration truth = sim::TruthOf(s);
    double e2[6] = {}, sig[6] = {};
    int n = 0;
    for (int r = 0; r < runs; ++r) {
      calib::SolveOptions o = With(KinematicsModel::kAxes);
      o.check_pose_fit = false;
      auto sol = calib::Solve(sim::Observe(s, sigma, 500 + static_cast<std::uint64_t>(r)), o);
      if (!sol || !sol->has_stddev) continue;
      ++n;
      const auto& c = sol->calibration;
      const auto& u = sol->stddev;
      const double err[6] = {c.intrinsics.ku - truth.intrinsics.ku,
                             c.intrinsics.u0 - truth.intrinsics.u0,
                             c.camera_from_robot.t.x() - truth.camera_from_robot.t.x(),
                             c.camera_from_robot.t.z() - truth.camera_from_robot.t.z(),
                             c.kinematics.axis_skew_rad - truth.kinematics.axis_skew_rad,
                             c.kinematics.axis_offset_m - truth.kinematics.axis_offset_m};
      const double sd[6] = {u.intrinsics[calib::kKu],
                            u.intrinsics[calib::kU0],
                            u.camera_from_robot_translation_m.x(),
                            u.camera_from_robot_translation_m.z(),
                            calib::DegToRad(u.axis_skew_deg),
                            u.axis_offset_m};
      for (int i = 0; i < 6; ++i) {
        e2[i] += err[i] * err[i];
        sig[i] += sd[i];
      }
    }
    if (n == 0) continue;
    std::printf("  %-20s ku %.2f  u0 %.2f  X tx %.2f  X tz %.2f  skew %.2f  offset %.2f\n",
                seq.name.c_str(), std::sqrt(e2[0] / n) / (sig[0] / n),
                std::sqrt(e2[1] / n) / (sig[1] / n), std::sqrt(e2[2] / n) / (sig[2] / n),
                std::sqrt(e2[3] / n) / (sig[3] / n), std::sqrt(e2[4] / n) / (sig[4] / n),
                std::sqrt(e2[5] / n) / (sig[5] / n));
  }
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 5;
  double sigma = 0.025;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--runs"))
      runs = std::atoi(argv[i + 1]);
    else if (!std::strcmp(argv[i], "--sigma"))
      sigma = std::atof(argv[i + 1]);
  }
  std::printf(
      "pthead real-axes benchmark: the ideal and the axes kinematics; X is camera_from_robot\n");
  Bound(sigma);
  Table(runs);
  Start(sigma);
  MonteCarlo(40 * runs, sigma);
  return 0;
}
