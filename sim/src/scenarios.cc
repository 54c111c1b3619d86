#include "pthead/sim/scenarios.h"

#include <cmath>

namespace pthead::sim {

Scenario PaperScenario() { return {"paper", Scene{}, PaperSequence(0, 0, 5, 0.0072)}; }

Scenario SixViewScenario() {
  Scenario s{"six-view", Scene{}, {}};
  for (auto [pan, tilt] :
       std::vector<std::pair<double, double>>{{0, 0}, {0, 8}, {8, 8}, {8, 0}, {-8, 0}, {-8, -8}}) {
    s.poses.push_back(calib::BaseFromRobot(calib::DegToRad(pan), calib::DegToRad(tilt)));
  }
  return s;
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
  Scenario s{"non-coplanar", Scene{}, PaperSequence(0, 0, 5, 0.0072)};
  s.scene.chart = TwoWingChart();
  s.scene.base_from_world.t = Eigen::Vector3d(0.0, -0.05, 1.0);
  return s;
}

}  // namespace pthead::sim
