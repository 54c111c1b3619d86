#include "pthead/daemon/planner.h"

#include <cstdio>

#include <chrono>
#include <cmath>

#include "pthead/calib/pointing.h"

namespace pthead::daemon {

using drivers::Steps;

calib::PanTilt AnglesOf(const Head& head, const Steps& steps) {
  const drivers::StepSize step = head.Resolution();
  return {calib::DegToRad(drivers::DegreesFromSteps(steps.pan, step.pan_deg)),
          calib::DegToRad(drivers::DegreesFromSteps(steps.tilt, step.tilt_deg))};
}

Result<calib::PanTiltRange> RangeOf(const Head& head, double approach_deg) {
  const drivers::StepLimits limits = head.Limits();
  const calib::PanTilt lo = AnglesOf(head, {limits.pan_min, limits.tilt_min});
  const calib::PanTilt hi = AnglesOf(head, {limits.pan_max, limits.tilt_max});
  const double up = calib::DegToRad(approach_deg);
  const calib::PanTiltRange range{lo.pan_rad + up, hi.pan_rad, lo.tilt_rad + up, hi.tilt_rad};
  if (range.pan_min > range.pan_max || range.tilt_min > range.tilt_max) {
    char text[320];
    std::snprintf(text, sizeof text,
                  "the limits (pan %.4g to %.4g, tilt %.4g to %.4g degrees) are narrower than "
                  "the %g degrees every view is approached from below by (sequence.approach_deg): "
                  "widen the limits or lower sequence.approach_deg",
                  calib::RadToDeg(lo.pan_rad), calib::RadToDeg(hi.pan_rad),
                  calib::RadToDeg(lo.tilt_rad), calib::RadToDeg(hi.tilt_rad), approach_deg);
    return MakeError(ErrorCode::kLimit, text);
  }
  return range;
}

namespace {

// The run's timing from the unit's speeds (steps) and the measured frame
// period; empty without the speeds.
std::optional<calib::RunTiming> TimingOf(const Head& head, const PlanSpec& spec,
                                         double approach_deg) {
  const std::optional<drivers::PanTiltSpeeds> speeds = head.Speeds();
  if (!speeds) return std::nullopt;
  const drivers::StepSize step = head.Resolution();
  auto axis = [](const drivers::AxisSpeed& a, double step_deg) {
    return calib::AxisDynamicsOfSteps(static_cast<double>(a.steps_per_s),
                                      static_cast<double>(a.steps_per_s2), step_deg);
  };
  calib::RunTiming t;
  t.pan = axis(speeds->pan, step.pan_deg);
  t.tilt = axis(speeds->tilt, step.tilt_deg);
  t.settle_s = spec.settle_s;
  t.frame_s = head.FramePeriodS().value_or(0);
  t.first_frame_s = head.FrameWaitS().value_or(0);
  t.frames = spec.frames;
  t.approach_rad = calib::DegToRad(approach_deg);
  t.finish_s_per_view = spec.finish_s_per_view;
  return t;
}

}  // namespace

std::optional<double> SceneRunSeconds(const Head& head, const Steps& start,
                                      const std::vector<Steps>& targets, double settle_s,
                                      int frames, double approach_deg) {
  PlanSpec spec;
  spec.settle_s = settle_s;
  spec.frames = frames;
  std::optional<calib::RunTiming> t = TimingOf(head, spec, approach_deg);
  if (!t) return std::nullopt;
  calib::RunTiming one = *t;
  one.frames = 2;
  double s = calib::FramesSeconds(one);  // the start before the run
  calib::PanTilt at = AnglesOf(head, start);
  for (const Steps& target : targets) {
    const calib::PanTilt next = AnglesOf(head, target);
    s += calib::LegSeconds(at, next, *t) + settle_s + calib::FramesSeconds(*t);
    at = next;
  }
  one.frames = 1;
  one.approach_rad = 0;
  return s + calib::LegSeconds(at, AnglesOf(head, start), one) + settle_s +
         calib::FramesSeconds(one);
}

namespace {

// `angles` timed with and without the finishing work.
void Time(const std::vector<calib::PanTilt>& angles, std::optional<calib::RunTiming> timing,
          Prediction* out) {
  if (!timing) return;
  out->seconds = calib::RunSeconds(angles, *timing);
  timing->finish_s_per_view = 0;
  out->motion_seconds = calib::RunSeconds(angles, *timing);
}

// The sequence through `angles` on whole steps: its targets and motions.
void OnSteps(const Head& head, const std::vector<calib::PanTilt>& angles, Prediction* out) {
  const drivers::StepSize step = head.Resolution();
  for (const calib::PanTilt& a : angles) {
    const Steps s = head.StepsFromDegrees(calib::RadToDeg(a.pan_rad), calib::RadToDeg(a.tilt_rad));
    if (!out->targets.empty()) {
      const Steps& prev = out->targets.back();
      // Whole steps in degrees: StepsFromDegrees gives these steps back.
      out->motions.push_back({drivers::DegreesFromSteps(s.pan - prev.pan, step.pan_deg),
                              drivers::DegreesFromSteps(s.tilt - prev.tilt, step.tilt_deg)});
    }
    out->targets.push_back(s);
  }
}

// The image noise a plan is for: the calibration's, for its frames a view,
// scaled to the plan's (or the spec's own); and into out->frame_noise, where
// the plan chooses its frames, the part of it fresh in every frame.
Result<double> PlanNoise(const calib::CalibrationFile& estimate, const PlanSpec& spec,
                         PlanOutcome* out) {
  const calib::Solution& solution = estimate.solution;
  const auto estimate_frames = static_cast<double>(estimate.frames_per_view);
  const double sigma_px = spec.image_sigma_px.value_or(solution.report.image_sigma_px *
                                                       std::sqrt(estimate_frames / spec.frames));
  if (!(sigma_px > 0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the calibration records no image noise: give image_sigma_px");
  }
  if (spec.ChoosesFrames() && spec.fresh_sigma_px) {
    // What averaging cannot shrink: the calibration's noise less the fresh
    // part its frames left (none, should the fresh part measure more).
    const double fresh = *spec.fresh_sigma_px, measured = solution.report.image_sigma_px;
    out->frame_noise = calib::FrameNoise{
        fresh, std::sqrt(std::max(0.0, measured * measured - fresh * fresh / estimate_frames))};
  }
  return sigma_px;
}

// The paper's sequence (SequenceConfig's default) from the plan's start, at
// the run's own frames a view: its predicted sigmas and time, into out->paper.
Status PredictPaperSequence(const Head& head, const calib::Chart& chart, const PlanSpec& spec,
                            const calib::PointingModel& model, const calib::PlanRequest& request,
                            double sigma_px, PlanOutcome* out) {
  std::vector<calib::PanTilt> paper = {request.start};
  for (const Motion& m : SequenceConfig().motions) {
    paper.push_back({paper.back().pan_rad + calib::DegToRad(m.pan_deg),
                     paper.back().tilt_rad + calib::DegToRad(m.tilt_deg)});
  }
  OnSteps(head, paper, &out->paper);
  out->paper.frames_per_view = spec.frames;
  out->paper.image_sigma_px = out->frame_noise ? out->frame_noise->At(spec.frames) : sigma_px;
  auto predicted =
      calib::PredictUncertainty(model, chart, paper, out->paper.image_sigma_px, request.solve);
  if (!predicted) return predicted.error().With("predicting the paper's sequence");
  out->paper.stddev = *predicted;
  Time(paper, TimingOf(head, spec, 0), &out->paper);
  return {};
}

}  // namespace

// Named steps: the noise, the request, the candidates (kept for the next
// plan), the plan, then the paper's sequence beside it.
Result<PlanOutcome> PlanOnHead(const Head& head, const calib::Chart& chart,
                               const calib::CalibrationFile& estimate, const Steps& start,
                               const PlanSpec& spec,
                               std::optional<calib::PlanCandidates>* candidates) {
  const calib::Solution& solution = estimate.solution;
  for (const auto& a : solution.pan_tilt) {
    if (!a) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "the calibration has a view without pan and tilt angles (a general "
                       "robot's): plan from a calibration made on the head");
    }
  }
  PlanOutcome out;
  out.calibration = estimate.created;
  out.frame_period_s = head.FramePeriodS();
  out.frame_wait_s = head.FrameWaitS();
  out.finish_s_per_view = spec.finish_s_per_view;
  out.settle_s = spec.settle_s;
  auto sigma_px = PlanNoise(estimate, spec, &out);
  if (!sigma_px) return sigma_px.error();
  const calib::PointingModel model = calib::PointingModelOf(solution);

  calib::PlanRequest request;
  request.views = spec.views;
  request.objective = spec.objective;
  auto range = RangeOf(head, spec.approach_deg);
  if (!range) return range.error();
  request.range = *range;
  request.start = AnglesOf(head, start);
  request.image_sigma_px = *sigma_px;
  request.frame_noise = out.frame_noise;
  request.solve = spec.solve;
  request.timing = TimingOf(head, spec, spec.approach_deg);
  request.max_seconds = spec.max_seconds;
  if (spec.max_seconds && !request.timing) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "max_seconds needs the unit's speeds, and the unit did not report them");
  }
  const std::string planning = "planning " + std::to_string(spec.views) + " views";
  std::optional<calib::PlanCandidates> found;
  std::optional<calib::PlanCandidates>& kept = candidates ? *candidates : found;
  if (!kept) {
    auto c = calib::FindCandidates(model, chart, estimate.image_size, request);
    if (!c) return c.error().With(planning);
    kept = std::move(*c);
  }
  const auto chosen_from = std::chrono::steady_clock::now();
  auto plan = calib::PlanViews(model, chart, *kept, request);
  if (!plan) return plan.error().With(planning);
  OnSteps(head, plan->angles, &out.planned);
  out.planned.stddev = plan->predicted;
  out.planned.frames_per_view = plan->frames;
  out.planned.image_sigma_px = plan->image_sigma_px;
  if (request.timing) request.timing->frames = plan->frames;
  Time(plan->angles, request.timing, &out.planned);
  if (Status s = PredictPaperSequence(head, chart, spec, model, request, *sigma_px, &out); !s) {
    return s.error();
  }
  out.choosing_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - chosen_from).count();
  return out;
}

nlohmann::json ToJson(const PlanOutcome& plan, calib::KinematicsModel kinematics) {
  auto sequence = [&](const Prediction& p) {
    nlohmann::json motions = nlohmann::json::array();
    for (const Motion& m : p.motions)
      motions.push_back({{"pan_deg", m.pan_deg}, {"tilt_deg", m.tilt_deg}});
    nlohmann::json targets = nlohmann::json::array();
    for (const Steps& s : p.targets) targets.push_back({s.pan, s.tilt});
    return nlohmann::json{
        {"views", p.targets.size()},
        {"motions", motions},
        {"targets_steps", targets},
        {"predicted_stddev", calib::StddevToJson(p.stddev, kinematics)},
        {"frames_per_view", p.frames_per_view},
        {"image_sigma_px", p.image_sigma_px},
        {"predicted_seconds", p.seconds ? nlohmann::json(*p.seconds) : nullptr},
        {"motion_seconds", p.motion_seconds ? nlohmann::json(*p.motion_seconds) : nullptr}};
  };
  nlohmann::json j = sequence(plan.planned);
  j["paper"] = sequence(plan.paper);
  j["image_noise"] = plan.frame_noise
                         ? nlohmann::json{{"fresh_px", plan.frame_noise->fresh_px},
                                          {"repeating_px", plan.frame_noise->repeating_px}}
                         : nlohmann::json(nullptr);
  j["frame_period_s"] = plan.frame_period_s ? nlohmann::json(*plan.frame_period_s) : nullptr;
  j["frame_wait_s"] = plan.frame_wait_s ? nlohmann::json(*plan.frame_wait_s) : nullptr;
  j["finish_seconds_per_view"] = plan.finish_s_per_view;
  j["settle_seconds"] = plan.settle_s;
  j["calibration"] = plan.calibration;
  return j;
}

}  // namespace pthead::daemon
