#include "pthead/sim/scenarios.h"

#include <cmath>

namespace pthead::sim {

Scenario PanTiltScenario(std::string name, Scene scene, const SimPanTiltConfig& head,
                         const std::vector<calib::PanTilt>& angles) {
  const ModelAxes axes = ModelAxesOf(head);
  const calib::Rigid shift{Eigen::Matrix3d::Identity(), axes.shift};
  scene.camera_from_robot = scene.camera_from_robot * shift;
  scene.base_from_world = shift.Inverse() * scene.base_from_world;
  Scenario s{std::move(name), scene, {}, angles, axes.kinematics};
  for (const auto& a : angles) s.poses.push_back(calib::BaseFromRobot(a, axes.kinematics));
  return s;
}

calib::PanTiltRange RangeOf(const SimPanTiltConfig& unit) {
  auto rad = [](long steps, double step_deg) {
    return calib::DegToRad(static_cast<double>(steps) * step_deg);
  };
  return {rad(unit.limits.pan_min, unit.step.pan_deg), rad(unit.limits.pan_max, unit.step.pan_deg),
          rad(unit.limits.tilt_min, unit.step.tilt_deg),
          rad(unit.limits.tilt_max, unit.step.tilt_deg)};
}

calib::Calibration TruthOf(const Scenario& s) {
  return {s.scene.intrinsics, s.scene.camera_from_robot, s.scene.CameraFromWorld(s.poses[0]),
          s.kinematics};
}

calib::Problem Observe(const Scenario& s, double sigma_px, std::uint64_t seed) {
  calib::Problem p = ProjectViews(s.scene, s.poses, sigma_px, seed);
  for (size_t k = 0; k < p.views.size() && k < s.angles.size(); ++k) {
    p.views[k].pan_tilt = s.angles[k];
    p.views[k].base_from_robot = calib::BaseFromRobot(s.angles[k].pan_rad, s.angles[k].tilt_rad);
  }
  return p;
}

Scenario PaperScenario() {
  return PanTiltScenario("paper", Scene{}, SimPanTiltConfig{}, PaperAngles(0, 0, 5, 0.0072));
}

std::vector<calib::PanTilt> SixViewAngles() {
  std::vector<calib::PanTilt> angles;
  for (auto [pan, tilt] :
       std::vector<std::pair<double, double>>{{0, 0}, {0, 8}, {8, 8}, {8, 0}, {-8, 0}, {-8, -8}}) {
    angles.push_back({calib::DegToRad(pan), calib::DegToRad(tilt)});
  }
  return angles;
}

Scenario SixViewScenario() {
  return PanTiltScenario("six-view", Scene{}, SimPanTiltConfig{}, SixViewAngles());
}

calib::Chart TwoWingChart() {
  calib::Chart chart;
  chart.type = calib::Chart::Type::kPoints;
  const double c = std::cos(calib::DegToRad(30)), s = std::sin(calib::DegToRad(30));
  for (int side : {-1, 1}) {
    for (int k = 0; k < 5; ++k) {
      const double d = 0.02 + 0.025 * k;
      for (int j = 0; j < 5; ++j) chart.points.emplace_back(side * d * c, 0.025 * j, d * s);
    }
  }
  return chart;
}

Scenario NonCoplanarScenario() {
  Scene scene;
  scene.chart = TwoWingChart();
  scene.base_from_world.t = Eigen::Vector3d(0.0, -0.05, 1.0);
  return PanTiltScenario("non-coplanar", scene, SimPanTiltConfig{}, PaperAngles(0, 0, 5, 0.0072));
}

}  // namespace pthead::sim
