// Planned views against the paper's sequence (calib/planning.h). For three
// geometries (the shipped simulated head, the chart nearer and farther, the
// camera further off the axes) and each sequence (the paper's, planned 3, 8
// and 12 views, balanced objective), prints with no pass/fail: the sigmas of
// ku and of the hand-eye translation predicted before moving, the RMS error
// against the ground truth achieved over seeded solves, and how long the
// planning took.
//
//   plan_bench [--runs N] [--sigma PX]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "pthead/calib/planning.h"
#include "pthead/sim/scenarios.h"

using namespace pthead;

namespace {

struct Geometry {
  std::string name;
  sim::Scene scene;
};

std::vector<Geometry> Geometries() {
  Geometry shipped{"shipped (chart at 1 m)", {}};
  Geometry near{"chart at 0.6 m", {}};
  near.scene.base_from_world.t = Eigen::Vector3d(-0.1, -0.07, 0.6);
  Geometry far{"chart at 1.6 m", {}};
  far.scene.base_from_world.t = Eigen::Vector3d(-0.1, -0.07, 1.6);
  Geometry off{"camera 15 cm off the axes", {}};
  off.scene.camera_from_robot.t = Eigen::Vector3d(0.05, 0.15, -0.1);
  return {shipped, near, far, off};
}

struct Achieved {
  double ku = 0, t = 0;
};

Achieved Solves(const sim::Scene& scene, const std::vector<calib::PanTilt>& angles, double sigma,
                int runs) {
  const sim::Scenario sc = sim::PanTiltScenario("bench", scene, sim::SimPanTiltConfig{}, angles);
  const calib::Calibration truth = sim::TruthOf(sc);
  Achieved a;
  int ok = 0;
  for (int r = 0; r < runs; ++r) {
    auto sol = calib::Solve(sim::Observe(sc, sigma, 1000 + static_cast<std::uint64_t>(r)), {});
    if (!sol.ok()) continue;
    ++ok;
    const double dku = sol->calibration.intrinsics.ku - truth.intrinsics.ku;
    a.ku += dku * dku;
    a.t += (sol->calibration.camera_from_robot.t - truth.camera_from_robot.t).squaredNorm();
  }
  if (ok == 0) return {NAN, NAN};
  return {std::sqrt(a.ku / ok), std::sqrt(a.t / ok)};
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 20;
  double sigma = 0.03;
  for (int i = 1; i + 1 < argc; i += 2) {
    if (std::strcmp(argv[i], "--runs") == 0) runs = std::atoi(argv[i + 1]);
    if (std::strcmp(argv[i], "--sigma") == 0) sigma = std::atof(argv[i + 1]);
  }
  std::printf("image noise %.3f px, %d seeded solves a row; sigma ku in px, t in mm\n\n", sigma,
              runs);
  std::printf(
      "| geometry | sequence | predicted ku | achieved ku | predicted t | achieved t | "
      "planning ms |\n|---|---|---|---|---|---|---|\n");
  const calib::PanTiltRange range{calib::DegToRad(-180), calib::DegToRad(180), calib::DegToRad(-45),
                                  calib::DegToRad(30)};
  for (const Geometry& g : Geometries()) {
    const std::vector<calib::PanTilt> paper = sim::PaperAngles(0, 0, 5, 0.0072);
    const sim::Scenario sc = sim::PanTiltScenario("paper", g.scene, sim::SimPanTiltConfig{}, paper);
    calib::PointingModel model;
    model.calibration = sim::TruthOf(sc);
    model.view0 = paper[0];
    auto row = [&](const std::string& name, const std::vector<calib::PanTilt>& angles,
                   double planning_ms) {
      auto predicted = calib::PredictUncertainty(model, sc.scene.chart, angles, sigma, {});
      const Achieved a = Solves(g.scene, angles, sigma, runs);
      if (!predicted.ok()) {
        std::printf("| %s | %s | %s |\n", g.name.c_str(), name.c_str(),
                    predicted.error().message.c_str());
        return;
      }
      std::printf("| %s | %s | %.3f | %.3f | %.3f | %.3f | %.0f |\n", g.name.c_str(), name.c_str(),
                  predicted->intrinsics[calib::kKu], a.ku,
                  predicted->camera_from_robot_translation_m.norm() * 1e3, a.t * 1e3, planning_ms);
    };
    row("paper (3 views)", paper, 0);
    for (int views : {3, 8, 12}) {
      calib::PlanRequest request;
      request.views = views;
      request.range = range;
      request.start = paper[0];
      request.image_sigma_px = sigma;
      const auto t0 = std::chrono::steady_clock::now();
      auto plan = calib::PlanViews(model, sc.scene.chart, sc.scene.image_size, request);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (!plan.ok()) {
        std::printf("| %s | planned %d | %s |\n", g.name.c_str(), views,
                    plan.error().message.c_str());
        continue;
      }
      row("planned " + std::to_string(views), plan->angles, ms);
    }
  }
  return 0;
}
