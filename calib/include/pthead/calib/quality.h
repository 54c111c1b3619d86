// Is a calibration good? A verdict in working units (docs/calibration.md,
// "Quality"): how far a point may be imaged from where the calibration
// puts it, at the image's centre and corners, at the chart's distance and at
// a stated range; how far the head may point off over its range; which
// estimated parameters the views did not determine; and whether the model
// fits. `good`, `usable` or `poor`, with the reasons.
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pthead/calib/problem.h"
#include "pthead/calib/solver.h"

namespace pthead::calib {

struct QualityOptions {
  double range_m = 5;  // the stated range (config quality.range_m)
  // The pan and tilt range pointing is assessed over, degrees: the unit's.
  double pan_min_deg = -30, pan_max_deg = 30;
  double tilt_min_deg = -20, tilt_max_deg = 20;
  // Thresholds: good at most the first, poor above the second.
  double good_px = 0.5, poor_px = 5.0;     // projection sigma at a corner at range_m
  double good_deg = 0.01, poor_deg = 0.1;  // pointing sigma over the range
};

struct Quality {
  std::string verdict;  // "good", "usable" or "poor"
  std::vector<std::string> reasons;
  double range_m = 0;           // the options' range
  double chart_distance_m = 0;  // view 0's chart, from the camera
  // One-sigma radial projection error (px) of a point fixed to the head's
  // base, imaged at the centre and at the corners (top left, top right,
  // bottom left, bottom right), at the chart's distance and at range_m.
  std::array<double, 5> at_chart_px{}, at_range_px{};
  double pointing_deg = 0;  // the largest over the range, at range_m
  double pan_min_deg = 0, pan_max_deg = 0, tilt_min_deg = 0, tilt_max_deg = 0;  // that range
  std::vector<std::string> undetermined;                                        // "k3 0.75 +- 0.91"
};

// The verdict of `solution` on images of `size`: poor without a
// covariance, with a misfit warning, a parameter its views did not
// determine (|value| < sigma, for skew and distortion), or an error above
// the poor thresholds; good with every error within the good ones; usable
// between.
Quality AssessQuality(const Solution& solution, ImageSize size, const QualityOptions& options);

// The centres of a cols x rows grid of cells over an image of `size`
// (row-major, top row first), and a cols x rows grid over the options' pan
// (columns, from pan_min_deg) and tilt (rows, from tilt_max_deg down)
// range, ends included: where maps and comparisons are evaluated.
std::vector<Eigen::Vector2d> CellCentres(ImageSize size, int cols, int rows);
std::vector<PanTilt> PanTiltGrid(const QualityOptions& options, int cols, int rows);

// The one-sigma radial projection error (px) of a point fixed to the
// head's base at `range_m` along each pixel's ray, on a cols x rows grid of
// cell centres over the image (row-major, top row first): the report's map.
// Empty (no sigma) without a covariance.
struct UncertaintyMap {
  int cols = 0, rows = 0;
  double range_m = 0;
  std::vector<double> sigma;  // px (projection) or degrees (pointing)
};
UncertaintyMap ProjectionUncertaintyMap(const Solution& solution, ImageSize size, double range_m,
                                        int cols = 32, int rows = 24);
// The one-sigma pointing error (degrees) at range_m, as AssessQuality
// takes it, on a cols x rows grid over the options' pan (columns, from
// pan_min_deg) and tilt (rows, from tilt_max_deg down) range.
UncertaintyMap PointingUncertaintyMap(const Solution& solution, const QualityOptions& options,
                                      int cols = 25, int rows = 15);

// calibration.json's `quality` (docs/files.md).
nlohmann::json ToJson(const Quality& quality);

// The options a calibration.json `quality` member was assessed with: its
// range_m, pan_deg and tilt_deg, each where present and valid (a positive
// range, spans [lo, hi] with lo < hi), else the defaults. *has_spans, when
// given, says whether both spans were recorded.
QualityOptions QualityOptionsOf(const nlohmann::json& quality, bool* has_spans = nullptr);

}  // namespace pthead::calib
