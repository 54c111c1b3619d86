// Checking a calibration on views it was not solved from: where to put the
// head so that the whole chart is seen, and how far the corners found there
// are from where the calibration predicts them, against how far they should
// be (the image noise, and the calibration's own uncertainty propagated).
#pragma once

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pthead/calib/planning.h"
#include "pthead/calib/pointing.h"
#include "pthead/calib/problem.h"
#include "pthead/result.h"

namespace pthead::calib {

// A verification's views are a session too, of at least 3 (files.md).
inline constexpr int kMinVerifyViews = 3;

struct PlanOptions {
  int views = 4;
  ViewConstraints constraints;    // where a pose counts as seeing the chart
  double min_separation_deg = 1;  // from the views the calibration used
};

// `options.views` poses within `range` at which `model` predicts the whole
// chart in view, spread over the poses where it is (farthest-point sampling
// in pan and tilt, starting from the calibration's own views `used`, which
// are avoided). kNotFound naming how many there are when there are fewer.
Result<std::vector<PanTilt>> PlanVerifyPoses(const PointingModel& model, const Chart& chart,
                                             ImageSize image_size, const PanTiltRange& range,
                                             const std::vector<PanTilt>& used,
                                             const PlanOptions& options);

// A view to check: the angles read back from the unit and the chart's points
// found in its image.
struct VerifyView {
  PanTilt at;
  std::vector<Eigen::Vector3d> world;
  std::vector<Eigen::Vector2d> measured;
};

struct ViewCheck {
  PanTilt at;
  std::vector<Eigen::Vector2d> predicted;  // per point
  double rms_px = 0;                       // measured minus predicted, radial RMS over the points
  double max_px = 0;                       // the largest
  double expected_rms_px = 0;              // sqrt(2 sigma^2 + mean prediction variance)
  double calibration_px = 0;               // the calibration's part: sqrt(mean prediction variance)
};

struct Verification {
  std::vector<ViewCheck> views;
  double image_sigma_px = 0;  // per coordinate, as the calibration estimated it
  double rms_px = 0;          // over every point of every view
  double expected_rms_px = 0;
  double rms_ratio = 0;  // rms_px / expected_rms_px
  // The verdict's measure: how many times its expected size the error is,
  // with the calibration's part weighed as the correlated error it is,
  // sqrt(r' S^-1 r / n) for the n residuals r and their covariance
  // S = sigma^2 I + J C J' (C the calibration's covariance, J the
  // predictions' Jacobian in its parameters). About 1 for an accurate
  // calibration, within a few percent; rms_ratio, in contrast, spreads
  // widely when the calibration's uncertainty dominates the expectation (the
  // paper's three views, extrapolated): one draw of a few parameters.
  double factor = 0;
  double tolerance = 0;  // the largest factor that is still ok
  bool ok = false;       // factor <= tolerance
};

// The default tolerance. The factor of an accurate calibration is 1 within
// about 1/sqrt(2n) (4 views of 54 corners: 0.03); detectors are slightly
// biased and the noise is itself estimated, so the default leaves room.
inline constexpr double kDefaultVerifyTolerance = 1.5;

// Predicts every view's points from `model` at the angles read back, and
// compares. `image_sigma_px` is the image noise per coordinate (a solution's
// report.image_sigma_px). kInvalidArgument for no views, a view without
// points, or points and world of different sizes.
Result<Verification> Verify(const PointingModel& model, double image_sigma_px,
                            const std::vector<VerifyView>& views,
                            double tolerance = kDefaultVerifyTolerance);

// The result as the protocol and `pthead-calibrate verify` give it
// (docs/calibration.md): per view and overall, and the verdict.
nlohmann::json ToJson(const Verification& verification);

}  // namespace pthead::calib
