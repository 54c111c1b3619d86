// Seeded synthetic scenarios with known ground truth, shared by the tests
// and the benchmarks: the paper's sequence, a wider six-view sequence, and a
// non-coplanar chart.
#pragma once

#include <string>
#include <vector>

#include "pthead/sim/scene.h"

namespace pthead::sim {

struct Scenario {
  std::string name;
  Scene scene;
  std::vector<calib::Rigid> poses;  // base_from_robot per view
};

// The paper: 9x6 chessboard of 25 mm at 1 m, tilt +5 then pan +5 degrees
// (whole steps of 0.0072 degrees).
Scenario PaperScenario();
// Six views with 8 degree motions about both axes.
Scenario SixViewScenario();
// The paper's sequence on a non-coplanar chart: two wings of 25 points each
// at +-30 degrees, for equation (9).
Scenario NonCoplanarScenario();
// A two-wing chart of explicit points (for the paper's closed form).
calib::Chart TwoWingChart();

}  // namespace pthead::sim
