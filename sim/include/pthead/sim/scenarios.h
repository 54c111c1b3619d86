// Seeded synthetic scenarios with known ground truth, shared by the tests
// and the benchmarks: the paper's sequence, a wider six-view sequence, and a
// non-coplanar chart.
#pragma once

#include <string>
#include <vector>

#include "pthead/calib/planning.h"
#include "pthead/calib/solver.h"
#include "pthead/sim/pan_tilt.h"
#include "pthead/sim/scene.h"

namespace pthead::sim {

struct Scenario {
  std::string name;
  Scene scene;                      // in the frames of `kinematics`
  std::vector<calib::Rigid> poses;  // the true base_from_robot per view
  // For a pan-tilt head: each view's angles, and the head's true kinematics
  // (conventions.md's `axes` model; zero skew and offset for an ideal head).
  std::vector<calib::PanTilt> angles;
  calib::Kinematics kinematics;
};

// A pan-tilt head built as `head` says (its axis_skew_deg and
// tilt_axis_offset_m), seeing `scene` at these angles: the ground truth in
// the frames of the `axes` model (ModelAxesOf).
Scenario PanTiltScenario(std::string name, Scene scene, const SimPanTiltConfig& head,
                         const std::vector<calib::PanTilt>& angles);

// The reach of `unit` (its step limits) in angles: +-180 degrees of pan and
// -45..+30 of tilt on the shipped simulated unit.
calib::PanTiltRange RangeOf(const SimPanTiltConfig& unit);

// The ground truth as the solver estimates it: intrinsics, camera_from_robot,
// camera_from_world of view 0 and the kinematics.
calib::Calibration TruthOf(const Scenario& scenario);

// What the solver gets from a pan-tilt scenario, as from a session: the
// exact projections at the true poses with noise of `sigma_px` (seeded),
// and per view its angles and the ideal kinematics' pose at them.
calib::Problem Observe(const Scenario& scenario, double sigma_px, std::uint64_t seed);

// The paper: 9x6 chessboard of 25 mm at 1 m, tilt +5 then pan +5 degrees
// (whole steps of 0.0072 degrees).
Scenario PaperScenario();
// Six views with 8 degree motions about both axes.
Scenario SixViewScenario();
// The angles of the six-view scenario.
std::vector<calib::PanTilt> SixViewAngles();
// The paper's sequence on a non-coplanar chart: two wings of 25 points each
// at +-30 degrees, for equation (9).
Scenario NonCoplanarScenario();
// A two-wing chart of explicit points (for the paper's closed form).
calib::Chart TwoWingChart();

}  // namespace pthead::sim
