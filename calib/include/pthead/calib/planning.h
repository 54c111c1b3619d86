// Planning the views of a calibration: which poses see the whole chart, how
// accurate a calibration from given views will be (the covariance of the
// joint model at the current estimate, before the head moves), and a greedy
// choice of views that makes it small.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string_view>
#include <vector>

#include "pthead/calib/pointing.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/solver.h"
#include "pthead/result.h"

namespace pthead::calib {

// The angles a head may reach (radians, inclusive).
struct PanTiltRange {
  double pan_min = 0, pan_max = 0;
  double tilt_min = 0, tilt_max = 0;
};

// Where a pose counts as seeing the chart.
struct ViewConstraints {
  double grid_deg = 0.5;  // candidate poses on this grid over the range
  // The chart's outline (a chessboard's outer squares) stays this fraction
  // of the image's smaller side inside the image.
  double margin = 0.05;
  double max_obliquity_deg = 50;  // between the optical axis and the chart's normal
};

// The poses on the grid over `range` at which `model` predicts the whole
// chart in view (in pan, then tilt, order). kInvalidArgument for a grid that
// is not positive.
Result<std::vector<PanTilt>> PosesSeeingTheChart(const PointingModel& model, const Chart& chart,
                                                 ImageSize image_size, const PanTiltRange& range,
                                                 const ViewConstraints& constraints);

// What a plan makes small.
enum class Objective {
  kBalanced,    // both below, px^2 and mm^2 + mrad^2 weighed alike
  kHandEye,     // camera_from_robot's variances: translation in mm^2, rotation in mrad^2
  kIntrinsics,  // the variances of ku, kv, u0 and v0, px^2
};
std::string_view ToString(Objective objective);
std::optional<Objective> ParseObjective(std::string_view name);

// The uncertainty a calibration from `angles` (view 0 first) would report
// at `model`'s estimate, with image noise `image_sigma_px`: the solver's
// own covariance (solver.h) of noise-free projections of `chart` at each
// view. `options` gives the camera model and the kinematics. The estimate's
// world frame is tied to the base by `model`'s view 0.
Result<Uncertainty> PredictUncertainty(const PointingModel& model, const Chart& chart,
                                       const std::vector<PanTilt>& angles, double image_sigma_px,
                                       const SolveOptions& options);

struct PlanRequest {
  int views = 8;  // all of them, the start among them
  Objective objective = Objective::kBalanced;
  PanTiltRange range;
  PanTilt start;  // view 0: where the head is
  ViewConstraints constraints;
  double image_sigma_px = 0.03;
  SolveOptions solve;  // the camera model and the kinematics to solve with
};

struct MotionPlan {
  std::vector<PanTilt> angles;  // view 0 (the start) first
  Uncertainty predicted;        // at request.image_sigma_px
};

// Greedy A-optimal selection: from the start, each next view the pose seen
// from (PosesSeeingTheChart) that most reduces the objective, computed from
// the views' Fisher information (each view's J^T J adds). kNotFound when
// fewer poses see the chart than views are asked for.
Result<MotionPlan> PlanViews(const PointingModel& model, const Chart& chart, ImageSize image_size,
                             const PlanRequest& request);

}  // namespace pthead::calib
