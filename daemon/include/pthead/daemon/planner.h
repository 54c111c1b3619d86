// Planning a calibration's views on this head (calib/planning.h): the
// head's reach and timing, the plan as motions the sequencer takes, and the
// paper's sequence predicted beside it. Pure but for reading the head's
// cached state (Head's any-thread readers): it never moves it.
#pragma once

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/calib/planning.h"
#include "pthead/daemon/head.h"

namespace pthead::daemon {

struct PlanSpec {
  int views = 8;  // 3 to 16, the start among them
  std::optional<double> max_seconds;
  calib::Objective objective = calib::Objective::kBalanced;
  std::optional<double> image_sigma_px;  // else the calibration's, for `frames` frames a view
  calib::SolveOptions solve;             // the camera model and kinematics to solve with
  // The run's (Service::PlanFor fills these from the sequence): each
  // view's wait after its move, before its first frame is asked for.
  double settle_s = 0;
  // The run settles by vision: Service::PlanNow times its settle as the
  // daemon's last run with the vision settle took it (settle_s until one has).
  bool vision_settle = false;
  int frames = 1;
  // Not fixed by the request: with max_seconds and the image noise fresh
  // in every frame (one frame's, Service::FreshNoisePx), and without
  // image_sigma_px, the plan chooses the frames a view instead
  // (calib::PlanRequest::frame_noise): the calibration's noise, at its
  // frames a view, is split into that part and the rest, which repeats.
  bool frames_free = false;
  std::optional<double> fresh_sigma_px;
  bool ChoosesFrames() const { return frames_free && max_seconds && !image_sigma_px; }
  double approach_deg = 0;  // 0: straight moves
  // The work after the last frame, a view (calib::RunTiming): as the
  // daemon's last run took it; 0 before the first.
  double finish_s_per_view = 0;
};

// A sequence, predicted.
struct Prediction {
  std::vector<Motion> motions;          // each from the view before, as `calibrate` takes them
  std::vector<drivers::Steps> targets;  // view 0 (the start) first
  calib::Uncertainty stddev;            // at image_sigma_px
  int frames_per_view = 1;
  double image_sigma_px = 0;
  // Moves, settles, frames and the return, or the finishing work where that
  // is longer; empty when the unit's speeds are unknown.
  std::optional<double> seconds;
  std::optional<double> motion_seconds;  // the same without the finishing work
};

struct PlanOutcome {
  Prediction planned;
  Prediction paper;  // the paper's sequence from the same start, straight moves
  // The noise as split to choose the frames a view; empty when they were not chosen.
  std::optional<calib::FrameNoise> frame_noise;
  std::optional<double> frame_period_s;  // empty: not measured yet, not counted in seconds
  std::optional<double> frame_wait_s;    // Head::FrameWaitS, counted for a view's first frame
  double finish_s_per_view = 0;          // PlanSpec's
  double settle_s = 0;                   // PlanSpec's
  std::string calibration;               // the estimate's `created`
  // Of the seconds PlanOnHead took, those after the candidates were found.
  double choosing_s = 0;
};

// The angles a head reaches: its limits (software and unit), raised by
// `approach_deg` at the low ends so that every view can be approached from
// below; kLimit, naming both, when that leaves no angle.
Result<calib::PanTiltRange> RangeOf(const Head& head, double approach_deg);
calib::PanTilt AnglesOf(const Head& head, const drivers::Steps& steps);

// Plans `spec.views` views from `start` with `estimate`'s model of the
// camera and the chart as seen now. With `candidates`, the poses to choose
// from are kept there, or taken from there when a plan from the same
// estimate and start, with a spec that differs at most in its views, bound
// and objective, found them before (calib::PlanCandidates).
Result<PlanOutcome> PlanOnHead(const Head& head, const calib::Chart& chart,
                               const calib::CalibrationFile& estimate, const drivers::Steps& start,
                               const PlanSpec& spec,
                               std::optional<calib::PlanCandidates>* candidates = nullptr);

// The physical minimum of a scene calibration's run (Sequencer::RunScene)
// from `start`: two frames there; `targets` in order, each reached moving
// up (`approach_deg`), settled `settle_s` and seen in `frames` frames; the
// straight return, its settle and a frame. The moves at the unit's reported
// speed and acceleration (calib::RunSeconds), the frames at the camera's
// measured period; none without the speeds.
std::optional<double> SceneRunSeconds(const Head& head, const drivers::Steps& start,
                                      const std::vector<drivers::Steps>& targets, double settle_s,
                                      int frames, double approach_deg);

// calibration.plan's result (docs/protocol.md).
nlohmann::json ToJson(const PlanOutcome& plan, calib::KinematicsModel kinematics);

}  // namespace pthead::daemon
