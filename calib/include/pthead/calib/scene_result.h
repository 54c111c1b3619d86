// What a calibration on the scene gave (scene.h), without OpenCV: its
// counts, the chart solver's Solution of it, and calibration.json's
// `scene` member, for the tools that read and write calibrations.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/calib/scene_solver.h"
#include "pthead/calib/solver.h"

namespace pthead::calib {

// What the scene gave: the solution and its counts (calibration.json's
// `scene`, docs/files.md).
struct SceneCalibration {
  SceneSolution solution;
  int views = 0;
  int tracks = 0;                // points seen in two views or more
  double features_per_view = 0;  // the mean
  int fewest_features = 0;       // the view with the fewest
  double inlier_share = 0;       // of the observations
  double distinct_share = 0;     // of the matches, unlike any other feature
  double offset_m = 0;           // the offset's length, held
  std::string offset_from;       // where it came from ("chart calibration", "config")
};

// The calibration as the chart solver's Solution (calibration.json's
// intrinsics, camera_from_robot, stddev with its covariance; view 0's pose
// for pointing): camera_from_world is not known.
Solution SolutionOfScene(const SceneCalibration& scene, const std::vector<PanTilt>& angles);

// A scene session's angles (files.h: target scene), view by view.
std::vector<PanTilt> SceneAngles(const Session& session);

// calibration.json's `scene` member.
nlohmann::json ToJson(const SceneCalibration& scene);

}  // namespace pthead::calib
