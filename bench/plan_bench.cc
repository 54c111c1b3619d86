// Planned views against the paper's sequence (calib/planning.h). For three
// geometries (the shipped simulated head, the chart nearer and farther, the
// camera further off the axes) and each sequence (the paper's, planned 3, 8
// and 12 views, and 8 views planned within 3 times the paper's seconds,
// of one frame a view and of as many as the plan chooses; balanced
// objective), prints with no pass/fail: the sigmas of ku and of the
// hand-eye translation predicted before moving, the RMS error against the
// ground truth achieved over seeded solves, the run's seconds on the
// simulated unit (calib::RunSeconds: its speed and acceleration, the
// daemon's default settle, one frame a view unless chosen; the planned runs approach
// every view from below) and how long the planning took. With --distances,
// instead, the paper's sigmas over planned 8's, both ways, for the chart
// from 0.5 to 2 m in front of the head.
//
//   plan_bench [--runs N] [--sigma PX] [--distances]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "pthead/calib/planning.h"
#include "pthead/daemon/config.h"
#include "pthead/sim/camera.h"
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

// The shipped simulated unit's run timing, with the daemon's default settle.
calib::RunTiming SimTiming(bool approach) {
  const sim::SimPanTiltConfig unit;
  const daemon::SequenceConfig sequence;
  auto axis = [](const sim::AxisProfile& p, double step_deg) {
    return calib::AxisDynamicsOfSteps(p.speed_steps_s, p.accel_steps_s2, step_deg);
  };
  calib::RunTiming t;
  t.pan = axis(unit.pan, unit.step.pan_deg);
  t.tilt = axis(unit.tilt, unit.step.tilt_deg);
  t.settle_s = 1e-3 * sequence.settle_ms;
  t.frame_s = 1 / sim::SimCameraConfig{}.fps;
  t.approach_rad = approach ? calib::DegToRad(sequence.approach_deg) : 0;
  return t;
}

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

// The scene's estimate as the paper's sequence from (0, 0) gives it, here the truth.
struct Start {
  std::vector<calib::PanTilt> paper;
  calib::PointingModel model;
  calib::Chart chart;
  calib::ImageSize image_size;
};

Start StartOf(const sim::Scene& scene) {
  Start s;
  s.paper = sim::PaperAngles(0, 0, 5, 0.0072);
  const sim::Scenario sc = sim::PanTiltScenario("paper", scene, sim::SimPanTiltConfig{}, s.paper);
  s.model.calibration = sim::TruthOf(sc);
  s.model.view0 = s.paper[0];
  s.chart = sc.scene.chart;
  s.image_size = sc.scene.image_size;
  return s;
}

calib::PlanRequest RequestFor(const Start& s, int views, double sigma) {
  calib::PlanRequest request;
  request.views = views;
  request.range = {calib::DegToRad(-180), calib::DegToRad(180), calib::DegToRad(-45),
                   calib::DegToRad(30)};
  request.start = s.paper[0];
  request.image_sigma_px = sigma;
  request.timing = SimTiming(true);
  return request;
}

// The paper's predicted sigmas of ku and t over planned 8's, with the chart
// at each distance.
int Distances(double sigma) {
  std::printf("image noise %.3f px; the paper's predicted sigma over planned 8's\n\n", sigma);
  std::printf(
      "| chart at | paper ku px | planned 8 ku px | ku ratio | paper t mm | "
      "planned 8 t mm | t ratio |\n|---|---|---|---|---|---|---|\n");
  for (double z : {0.5, 0.6, 0.65, 0.7, 0.8, 1.0, 1.3, 1.6, 2.0}) {
    sim::Scene scene;
    scene.base_from_world.t.z() = z;
    const Start s = StartOf(scene);
    auto paper = calib::PredictUncertainty(s.model, s.chart, s.paper, sigma, {});
    auto plan = calib::PlanViews(s.model, s.chart, s.image_size, RequestFor(s, 8, sigma));
    if (!paper.ok() || !plan.ok()) {
      std::printf("| %.2f m | %s |\n", z,
                  (paper.ok() ? plan.error() : paper.error()).message.c_str());
      continue;
    }
    const double pku = paper->intrinsics[calib::kKu], eku = plan->predicted.intrinsics[calib::kKu];
    const double pt = paper->camera_from_robot_translation_m.norm() * 1e3;
    const double et = plan->predicted.camera_from_robot_translation_m.norm() * 1e3;
    std::printf("| %.2f m | %.3f | %.3f | %.1f | %.3f | %.3f | %.1f |\n", z, pku, eku, pku / eku,
                pt, et, pt / et);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 20;
  double sigma = 0.03;
  bool distances = false;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--distances") == 0) {
      distances = true;
    } else if (std::strcmp(argv[i], "--runs") == 0 && i + 1 < argc) {
      runs = std::atoi(argv[++i]);
    } else if (std::strcmp(argv[i], "--sigma") == 0 && i + 1 < argc) {
      sigma = std::atof(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: plan_bench [--runs N] [--sigma PX] [--distances]\n");
      return 2;
    }
  }
  if (distances) return Distances(sigma);
  std::printf("image noise %.3f px, %d seeded solves a row; sigma ku in px, t in mm\n\n", sigma,
              runs);
  std::printf(
      "| geometry | sequence | predicted ku | achieved ku | predicted t | achieved t | seconds | "
      "planning ms |\n|---|---|---|---|---|---|---|---|\n");
  for (const Geometry& g : Geometries()) {
    const Start s = StartOf(g.scene);
    auto row = [&](const std::string& name, const std::vector<calib::PanTilt>& angles,
                   double seconds, double planning_ms, double noise_px) {
      auto predicted = calib::PredictUncertainty(s.model, s.chart, angles, noise_px, {});
      const Achieved a = Solves(g.scene, angles, noise_px, runs);
      if (!predicted.ok()) {
        std::printf("| %s | %s | %s |\n", g.name.c_str(), name.c_str(),
                    predicted.error().message.c_str());
        return;
      }
      std::printf("| %s | %s | %.3f | %.3f | %.3f | %.3f | %.2f | %.0f |\n", g.name.c_str(),
                  name.c_str(), predicted->intrinsics[calib::kKu], a.ku,
                  predicted->camera_from_robot_translation_m.norm() * 1e3, a.t * 1e3, seconds,
                  planning_ms);
    };
    const double paper_s = calib::RunSeconds(s.paper, SimTiming(false));
    row("paper (3 views)", s.paper, paper_s, 0, sigma);
    auto planned = [&](const std::string& name, const calib::PlanRequest& request) {
      const auto t0 = std::chrono::steady_clock::now();
      auto plan = calib::PlanViews(s.model, s.chart, s.image_size, request);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      if (!plan.ok()) {
        std::printf("| %s | %s | %s |\n", g.name.c_str(), name.c_str(),
                    plan.error().message.c_str());
        return;
      }
      std::string views = std::to_string(plan->angles.size()) + " views";
      if (plan->frames > 1) views += " of " + std::to_string(plan->frames) + " frames";
      row(name + " (" + views + ")", plan->angles, plan->seconds.value_or(NAN), ms,
          plan->image_sigma_px);
    };
    for (int views : {3, 8, 12})
      planned("planned " + std::to_string(views), RequestFor(s, views, sigma));
    calib::PlanRequest bounded = RequestFor(s, 8, sigma);
    bounded.max_seconds = 3 * paper_s;
    planned("8 in 3x", bounded);
    // The frames a view chosen too, a quarter of the noise repeating in
    // every frame (as the daemon measures it on the simulated head); the
    // solves then draw independent noise of the averaged frames' sigma.
    bounded.frame_noise = calib::FrameNoise{sigma * std::sqrt(1 - 0.25 * 0.25), sigma * 0.25};
    planned("8 in 3x, frames chosen", bounded);
  }
  return 0;
}
