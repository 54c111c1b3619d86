// Cross-validation: do two calibrations of one head agree as well as their
// sigmas say they should (docs/calibration.md, "Comparing calibrations")?
//
// Two differences, each beside the difference the two covariances predict:
// - projection: a grid of pixels over the image is unprojected by the first
//   calibration to points at range_m, fixed to the head's base, and imaged
//   by the second; the second camera is first turned by the small rotation
//   that best aligns the two (as mrcal's differencing does), so what is
//   left is the intrinsics' difference, not the camera's mounting;
// - pointing: over the unit's pan-tilt range, the point the first
//   calibration images at its principal point at range_m is aimed at by
//   the second; the difference of the pan and tilt they would command.
// Each difference d (stacked over the grid) is whitened by its predicted
// covariance S = J_a C_a J_a^T + J_b C_b J_b^T (the calibrations are
// independent; J by central differences along each covariance): the factor
// sqrt(d^T S^+ d / rank S) is about 1 when they agree as they should and
// well above when one of them is wrong (a wrong step size, a moved camera).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/quality.h"
#include "pthead/calib/solver.h"
#include "pthead/result.h"

namespace pthead::calib {

struct CompareOptions {
  double range_m = 5;        // config quality.range_m
  int cols = 16, rows = 12;  // the projection grid (cell centres)
  // The pointing grid: pan_cols x tilt_rows angles over the unit's range.
  double pan_min_deg = -30, pan_max_deg = 30;
  double tilt_min_deg = -20, tilt_max_deg = 20;
  int pan_cols = 7, tilt_rows = 5;
  // Consistent while the factors (each part's, and both together) are at
  // most this.
  double max_factor = 2;
};

struct Difference {
  int cols = 0, rows = 0;
  // Per grid point (row-major, top row or highest tilt first): the size of
  // the difference (px, or degrees of pan and tilt together), and the
  // one-sigma size the covariances predict for it.
  std::vector<double> difference, predicted;
  double rms = 0, predicted_rms = 0, max = 0;
  double factor = 0;  // the whitened factor
  int dof = 0;        // the rank it is whitened over
};

struct Comparison {
  CompareOptions options;  // as compared
  double range_m = 0;
  Difference projection;                                          // px
  Eigen::Vector3d fitted_rotation_deg = Eigen::Vector3d::Zero();  // second camera's, fitted
  Difference pointing;                                            // degrees
  // Both differences whitened together, and the rank.
  double factor = 0;
  int dof = 0;
  double max_factor = 0;
  bool consistent = false;
  std::vector<std::string> reasons;  // a sentence for each part
};

// Compares `a` and `b`, calibrations of one head from images of `size`.
// kInvalidArgument when the image sizes differ; kDegenerate when either has
// no covariance, or a grid point cannot be aimed at.
Result<Comparison> CompareCalibrations(const Solution& a, const Solution& b, ImageSize size,
                                       const CompareOptions& options);

// Two calibration files: of one image size (kInvalidArgument otherwise).
Result<Comparison> CompareCalibrations(const CalibrationFile& a, const CalibrationFile& b,
                                       const CompareOptions& options);

// Cross-validation within one calibration: its views at even places (0, 2,
// ...) and at odd places (1, 3, ...) solved apart with `options`, and the
// two compared. For 6 views or more (kInvalidArgument below); a half that
// does not solve, or solves without a covariance, is its error.
Result<Comparison> CompareHalves(const Problem& problem, const SolveOptions& options,
                                 const CompareOptions& compare);

// calibration.json's `halves` (docs/files.md): the comparison without its
// per-point figures, or, where they could not be compared, {"verdict":
// "not compared", "reasons": [why]}.
nlohmann::json HalvesToJson(const Result<Comparison>& halves);

// A verdict with the halves' comparison: at best usable, with the reason,
// when they are inconsistent.
void WithHalves(const Comparison& halves, Quality* quality);

// The options of a verdict's range (quality.h): its range_m and the unit's
// pan-tilt range.
CompareOptions CompareOptionsOf(const QualityOptions& quality);
// The options of the verdict a calibration file records (its `quality`):
// the defaults where it records none.
CompareOptions CompareOptionsOf(const CalibrationFile& file);

// The comparison as `pthead-calibrate compare --json` and calibration.compare
// give it (docs/files.md, "Comparison").
nlohmann::json ToJson(const Comparison& comparison);

}  // namespace pthead::calib
