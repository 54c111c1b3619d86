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
  // of the image's smaller side inside the image, and `margin_sigmas` times
  // the predicted error of where it is imaged further in (the error from
  // the model's covariance, as Predict gives it: none without one).
  double margin = 0.02;
  double margin_sigmas = 3;
  double max_obliquity_deg = 50;  // between the optical axis and the chart's normal
};

// The poses on the grid over `range` at which `model` predicts the whole
// chart in view (in pan, then tilt, order). The grid passes through
// `through` (a plan's start), else through the range's low corner.
// kInvalidArgument for a grid that is not positive.
Result<std::vector<PanTilt>> PosesSeeingTheChart(const PointingModel& model, const Chart& chart,
                                                 ImageSize image_size, const PanTiltRange& range,
                                                 const ViewConstraints& constraints,
                                                 std::optional<PanTilt> through = std::nullopt);

// What a plan makes small.
enum class Objective {
  kBalanced,    // both below, px^2 and mm^2 + mrad^2 weighed alike
  kHandEye,     // camera_from_robot's variances: translation in mm^2, rotation in mrad^2
  kIntrinsics,  // the variances of ku, kv, u0 and v0, px^2
};
std::string_view ToString(Objective objective);
std::optional<Objective> ParseObjective(std::string_view name);
// "balanced", "hand_eye" or "intrinsics", for messages.
std::string ObjectiveNames();

// The uncertainty a calibration from `angles` (view 0 first) would report
// at `model`'s estimate, with image noise `image_sigma_px`: the solver's
// own covariance (solver.h) of noise-free projections of `chart` at each
// view. `options` gives the camera model and the kinematics. The estimate's
// world frame is tied to the base by `model`'s view 0.
Result<Uncertainty> PredictUncertainty(const PointingModel& model, const Chart& chart,
                                       const std::vector<PanTilt>& angles, double image_sigma_px,
                                       const SolveOptions& options);

// How long a run takes: each axis moves on a trapezoidal profile (both at
// once; a move lasts as long as the slower axis), then the settle, then
// `frames` frames at every view (FramesSeconds). With `approach_rad` > 0 every view
// is reached moving up: where an axis would come down, the head first goes
// `approach_rad` below the target, and view 0 is left and come back to from
// below on both axes (backlash; daemon/sequencer.h). After the last frame
// the head returns to view 0 while the run finishes its work (the last
// detections, the solve, writing the session and its report):
// `finish_s_per_view` seconds a view, and the run ends when both are done.
struct AxisDynamics {
  double speed_rad_s = 0;
  double accel_rad_s2 = 0;
};
// An axis's dynamics from a unit's figures in steps and its step size.
AxisDynamics AxisDynamicsOfSteps(double steps_per_s, double steps_per_s2, double step_deg);
struct RunTiming {
  AxisDynamics pan, tilt;
  double settle_s = 0;
  double frame_s = 0;  // the frame period
  int frames = 1;
  double approach_rad = 0;
  double finish_s_per_view = 0;  // 0: not counted
  // A view's first frame, from asking for it: half a period on average,
  // then the exposure and the delivery (0: one period, as the rest).
  double first_frame_s = 0;
};

// The seconds of a view's frames: the first, then a period each.
double FramesSeconds(const RunTiming& timing);

// Seconds of one axis's trapezoidal move over `distance_rad`.
double MoveSeconds(double distance_rad, const AxisDynamics& axis);
// Seconds from `from` to `to`, both axes at once, reached moving up on both
// when `approach_rad` > 0 (via a point below the target on each axis that
// comes down).
double LegSeconds(const PanTilt& from, const PanTilt& to, const RunTiming& t);
// Seconds of a run through `angles` (view 0 where the head is: no move and
// no settle there, but for its approach) and back to view 0, or to the end
// of its finishing work when that is longer.
double RunSeconds(const std::vector<PanTilt>& angles, const RunTiming& timing);
// Views 1.. reordered for a shorter run (nearest neighbour, then 2-opt);
// view 0 stays first.
std::vector<PanTilt> OrderForTime(std::vector<PanTilt> angles, const RunTiming& timing);

// The smallest distance (px) from the outline of a chessboard seen at
// `corners` (its outer squares, through the homography of the corners) to
// the image's edge; negative when it reaches outside. kInvalidArgument for
// corners that are not the chart's.
Result<double> ChartMarginPx(const Chart& chart, const std::vector<Eigen::Vector2d>& corners,
                             ImageSize image_size);

// The image noise of a view whose corners are averaged over `frames`
// frames (daemon/sequencer.h): a part fresh in every frame (the sensor's),
// which averaging shrinks, and a part the same in every frame of a pose
// (the detector's error on that rendering of the corners, what the camera
// model does not fit), which it does not.
struct FrameNoise {
  double fresh_px = 0;  // one frame's, one sigma on u and on v
  double repeating_px = 0;
  double At(int frames) const;  // sqrt(fresh^2 / frames + repeating^2)
};

struct PlanRequest {
  int views = 8;  // all of them, the start among them
  Objective objective = Objective::kBalanced;
  // With both: the run (RunSeconds, in the best order found) stays within
  // max_seconds; the plan is the best of those of 3 to `views` views.
  std::optional<RunTiming> timing;
  std::optional<double> max_seconds;
  PanTiltRange range;
  PanTilt start;  // view 0: where the head is
  ViewConstraints constraints;
  double image_sigma_px = 0.03;  // at timing->frames frames a view
  // With a time bound and this, the frames a view are chosen too, 1 to
  // max_frames (the same at every view), each number at the noise this
  // gives for it (image_sigma_px and timing->frames are then not used).
  // Four at most by default: on the simulated head more frames left the
  // estimates of ku, kv and t.z half as far again from the truth as their
  // sigmas (the detector's error on a rendered view is not quite
  // independent from corner to corner; docs/calibration.md, "Averaged
  // frames"), and four did not.
  std::optional<FrameNoise> frame_noise;
  int max_frames = 4;
  SolveOptions solve;  // the camera model and the kinematics to solve with
};

struct MotionPlan {
  std::vector<PanTilt> angles;    // view 0 (the start) first, in the order to visit
  int frames = 1;                 // a view: timing->frames, or as chosen
  double image_sigma_px = 0;      // at those frames
  Uncertainty predicted;          // at image_sigma_px
  std::optional<double> seconds;  // RunSeconds, with request.timing and those frames
};

// Greedy A-optimal selection: from the start, each next view the pose seen
// from (PosesSeeingTheChart) that most reduces the objective, computed from
// the views' Fisher information (each view's J^T J adds); then ordered for
// time (OrderForTime) when request.timing is given; within max_seconds,
// the least cost of the greedy plans of 3 to `views` views that fit, each
// pick leaving time for the views still to come; with frame_noise, the
// least cost of those for each number of frames a view (a view's
// information scales with 1 / its noise^2, its time with its frames).
// kNotFound when fewer poses see the chart than views are asked for;
// kInvalidArgument when max_seconds does not allow 3 views.
Result<MotionPlan> PlanViews(const PointingModel& model, const Chart& chart, ImageSize image_size,
                             const PlanRequest& request);

// What PlanViews chooses from: the start, then the poses that see the chart
// (PosesSeeingTheChart on the grid through the start), and each one's
// information at the model's estimate. They depend on the request's range,
// start, constraints and solve options, not on its views, objective or
// bound, so that plans which differ only in those share them.
struct PlanCandidates {
  std::vector<PanTilt> poses;   // the start first
  ViewInformation information;  // of each pose, in that order
};
Result<PlanCandidates> FindCandidates(const PointingModel& model, const Chart& chart,
                                      ImageSize image_size, const PlanRequest& request);
// PlanViews from candidates found for a request like this one.
Result<MotionPlan> PlanViews(const PointingModel& model, const Chart& chart,
                             const PlanCandidates& candidates, const PlanRequest& request);

}  // namespace pthead::calib
