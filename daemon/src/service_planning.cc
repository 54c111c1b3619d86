// The service's planning workflow: a plan from the current calibration (or
// the paper's sequence run first for one), the image noise measured for
// plans that choose their frames, and a planned calibration run as a job.
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>

#include "params.h"
#include "pthead/calib/detect.h"
#include "pthead/calib/files.h"
#include "pthead/daemon/sequencer.h"
#include "pthead/daemon/service.h"

namespace pthead::daemon {

using nlohmann::json;

PlanSpec Service::PlanFor(const SequenceSpec& spec) const {
  PlanSpec plan;
  plan.solve = spec.solve;
  plan.settle_s = 1e-3 * spec.settle_ms;
  plan.vision_settle = spec.settle.vision;
  plan.frames = spec.frames_per_view;
  plan.approach_deg = config_.sequence.ApproachDegFor(true);
  return plan;
}

Result<Service::Planned> Service::PlanNow(const calib::CalibrationFile& estimate,
                                          const drivers::Steps& start, PlanSpec plan,
                                          const Lease* lease) {
  using Clock = std::chrono::steady_clock;
  auto since = [](Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
  };
  const auto t0 = Clock::now();
  if (plan.ChoosesFrames()) {
    if (lease) {
      auto fresh = FreshNoisePx(*lease);
      if (!fresh) return fresh.error().With("measuring the image noise to plan frames");
    }
    if (const double fresh = fresh_sigma_px_; fresh > 0) plan.fresh_sigma_px = fresh;
  }
  std::atomic<double>& planning_s = planning_s_[plan.fresh_sigma_px ? 1 : 0];
  plan.finish_s_per_view = finish_s_per_view_;
  if (const double seen_ms = vision_settle_ms_; plan.vision_settle && seen_ms > 0) {
    // As long as the last run's vision settle took, to its settled frame's
    // exposure: that frame comes as a fixed settle's first frame does, but
    // for the half period a fixed settle waits on average for an exposure
    // to begin (Head::FrameWaitS).
    const double half_period_s = 0.5 * head_->FramePeriodS().value_or(0);
    plan.settle_s = std::max(0.0, 1e-3 * seen_ms - half_period_s);
  }
  // The bound is the whole planned calibration's, its planning too: as
  // long as the last one took.
  double planning = planning_s;
  const std::optional<double> asked = plan.max_seconds;
  if (asked) plan.max_seconds = *asked - planning;
  std::optional<calib::PlanCandidates> candidates;
  auto planned = PlanOnHead(*head_, config_.chart, estimate, start, plan, &candidates);
  planning_s = since(t0);
  if (asked && planning <= 0 && planned && planned->planned.seconds &&
      *planned->planned.seconds + planning_s > *asked) {
    // The first plan of its kind (frames a view given or chosen) since the
    // daemon started did not know how long planning takes, and does not
    // fit with it: again, from the same candidates, leaving time for that
    // plan and this one (its choosing alone, and half as long again: plans
    // vary). planning_s stays the first plan's, as long as a plan takes
    // that finds its candidates.
    planning = planning_s + 1.5 * planned->choosing_s;
    plan.max_seconds = *asked - planning;
    planned = PlanOnHead(*head_, config_.chart, estimate, start, plan, &candidates);
  }
  if (!planned) {
    if (!asked || planning <= 0) return planned.error();
    char text[96];
    std::snprintf(text, sizeof text, " (the %g s asked for, less the %.2f s planning takes)",
                  *asked, planning);
    return MakeError(planned.error().code, planned.error().message + text);
  }
  Planned out{*planned, ToJson(*planned, plan.solve.kinematics)};
  out.json["planning_seconds"] = since(t0);
  return out;
}

std::string Service::PlanKey(const calib::CalibrationFile& estimate, const drivers::Steps& start,
                             const PlanSpec& plan) {
  json key = {estimate.created,
              estimate.session,
              start.pan,
              start.tilt,
              plan.max_seconds ? json(*plan.max_seconds) : json(),
              static_cast<int>(plan.objective),
              plan.image_sigma_px ? json(*plan.image_sigma_px) : json(),
              calib::ToString(plan.solve.model),
              calib::ToString(plan.solve.kinematics),
              plan.settle_s,
              plan.vision_settle,
              plan.frames,
              plan.frames_free,
              plan.approach_deg};
  return key.dump();
}

void Service::KeepAnswered(const calib::CalibrationFile& estimate, const drivers::Steps& start,
                           const PlanSpec& plan, const Planned& planned) {
  std::lock_guard lock(answered_mu_);
  answered_ = AnsweredPlan{PlanKey(estimate, start, plan), plan.views,
                           std::chrono::steady_clock::now(), planned};
}

std::optional<Service::Planned> Service::TakeAnswered(const calib::CalibrationFile& estimate,
                                                      const drivers::Steps& start,
                                                      const PlanSpec& plan) {
  std::lock_guard lock(answered_mu_);
  std::optional<AnsweredPlan> a = std::move(answered_);
  answered_.reset();
  if (!a) return std::nullopt;
  const double age =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - a->at).count();
  const int answered_views = static_cast<int>(a->planned.outcome.planned.motions.size()) + 1;
  if (age > kAnsweredPlanS || a->key != PlanKey(estimate, start, plan) ||
      (plan.views != a->views && plan.views != answered_views)) {
    return std::nullopt;
  }
  return std::move(a->planned);
}

namespace {
// Frames FreshNoisePx measures on: 4 tell the noise to some 4%, 2 to 7%.
constexpr int kFreshNoiseFrames = 4;
}  // namespace

Result<double> Service::FreshNoisePx(const Lease& lease) {
  if (const double known = fresh_sigma_px_; known > 0) return known;
  const calib::Chart& chart = config_.chart;
  if (chart.type != calib::Chart::Type::kChessboard) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the image noise is measured on a chessboard, and the config's chart is a "
                     "points chart: give frames_per_view");
  }
  // Still: a settle after the last move, as a run waits.
  std::int64_t after =
      std::max(drivers::MonotonicNowNs(),
               head_->LastMotionEndNs() + std::int64_t{1000000} * config_.sequence.settle_ms);
  std::vector<std::vector<Eigen::Vector2d>> corners;
  const auto timeout = std::chrono::milliseconds(config_.sequence.frame_timeout_ms);
  for (int k = 0; k < kFreshNoiseFrames; ++k) {
    auto frame = head_->FrameAfter(lease, after, timeout);
    if (!frame) return frame.error();
    after = frame->exposure_start_ns + 1;
    auto found = calib::FollowChessboard(frame->image, corners.empty() ? nullptr : &corners[0],
                                         chart.cols, chart.rows);
    if (!found) {
      return found.error().With("frame " + std::to_string(k + 1) + " of " +
                                std::to_string(kFreshNoiseFrames));
    }
    corners.push_back(std::move(*found));
  }
  auto fresh = calib::FreshNoisePx(corners);
  if (!fresh) return fresh.error();
  spdlog::info("the image noise fresh in every frame: {:.4f} px", *fresh);
  fresh_sigma_px_ = *fresh;
  return *fresh;
}

Result<json> Service::PlannedWork(const Lease& lease, const Job& job,
                                  const Sequencer::OnProgress& progress, const PlanSpec& plan,
                                  const std::optional<SequenceSpec>& run) {
  Sequencer sequencer(*head_, store_, config_.chart);
  auto estimate = CurrentChartCalibration("");
  const bool first = !estimate;
  const int paper_views = static_cast<int>(SequenceConfig().motions.size()) + 1;
  const int before = first ? SequenceStages(paper_views) : 0;
  int total = before + 1 + (run ? SequenceStages(plan.views) : 0);
  json estimate_json = {{"paper_sequence_run", first}};
  if (first) {
    // No estimate to plan from: the paper's sequence gives one (and the
    // current calibration, should the planned run fail).
    SequenceSpec paper = run.value_or(SequenceSpec(config_.sequence));
    paper.motions = SequenceConfig().motions;
    paper.quality = QualityOptions();
    paper.solve = plan.solve;
    paper.solve.method = calib::Method::kLm;
    paper.approach_deg = 0;
    paper.min_margin_px = 0;
    auto result = sequencer.Run(
        lease, paper,
        [&](const Progress& p) {
          progress({p.stage, total, "estimating: " + p.what});
        },
        job.cancel, job.stay);
    if (!result) return result.error().With("running the paper's sequence for an estimate");
    const json adopted = Adopt(*result, job);
    estimate_json["job"] = job.id;
    estimate_json["session_path"] = adopted["session_path"];
    estimate_json["note"] =
        "there was no calibration: the paper's sequence ran first for an estimate to plan from, "
        "and is the current calibration now";
    estimate = result->calibration;
  }
  progress({before + 1, total, "planning " + std::to_string(plan.views) + " views"});
  if (job.cancel) return Cancelled("planning");
  auto start = head_->Position(lease);
  if (!start) return start.error().With("reading the start position");
  // The plan calibration.plan just showed, where this run follows it.
  std::optional<Planned> shown = run ? TakeAnswered(*estimate, *start, plan) : std::nullopt;
  if (shown) spdlog::info("running the plan calibration.plan answered");
  auto planning =
      shown ? Result<Planned>(std::move(*shown)) : PlanNow(*estimate, *start, plan, &lease);
  if (!planning) return planning.error();
  if (!run) KeepAnswered(*estimate, *start, plan, *planning);
  const PlanOutcome& planned = planning->outcome;
  json& plan_json = planning->json;
  estimate_json["calibration"] = estimate->created;
  plan_json["estimate"] = estimate_json;
  if (!run) return plan_json;

  SequenceSpec spec = *run;
  spec.motions = planned.planned.motions;
  spec.frames_per_view = planned.planned.frames_per_view;
  spec.predicted = planned.planned.stddev;
  // The plan keeps the chart's outline a margin inside the image, and more
  // where the estimate is less sure; the captured image must show at least
  // half of the least margin.
  spec.min_margin_px = 0.5 * calib::ViewConstraints().margin *
                       std::min(estimate->image_size.width, estimate->image_size.height);
  const int views = static_cast<int>(spec.motions.size()) + 1;
  total = before + 1 + SequenceStages(views);
  auto result = sequencer.Run(
      lease, spec,
      [&](const Progress& p) {
        progress({before + 1 + p.stage, total, p.what});
      },
      job.cancel, job.stay);
  if (!result) return result.error();
  json doc = Adopt(*result, job);  // with predicted_stddev
  // The calibration's time from the planning on, as max_seconds bounds it.
  doc["seconds"] = plan_json["planning_seconds"].get<double>() + result->seconds;
  doc["predicted_seconds"] = plan_json["predicted_seconds"];
  doc["plan"] = plan_json;
  return doc;
}

void Service::CalibrationPlan(const json& params, const std::shared_ptr<Client>&, Done done) {
  if (Status s = OnlyKnown(
          params, {"views", "max_seconds", "objective", "image_sigma_px", "frames_per_view"});
      !s) {
    return done(s.error());
  }
  SequenceSpec spec(config_.sequence);
  spec.solve.model = config_.sequence.model;
  spec.solve.kinematics = config_.calibration.kinematics;
  if (Status s =
          IntegerIn(params, "frames_per_view", 1, calib::kMaxFramesPerView, &spec.frames_per_view);
      !s) {
    return done(s.error());
  }
  PlanSpec plan = PlanFor(spec);
  if (Status s = ReadPlanParams(params, &plan); !s) return done(s.error());
  auto estimate = CurrentChartCalibration("");
  if (!estimate) {
    // The answer waits for the paper's sequence, run as a job.
    StartJob(
        "calibrate", SequenceStages(3) + 1, "the paper's sequence, for calibration.plan's estimate",
        [this, plan](const Lease& lease, const Job& job, const Sequencer::OnProgress& progress)
            -> Result<json> { return PlannedWork(lease, job, progress, plan, std::nullopt); },
        std::move(done), true);
    return;
  }
  // Nothing moves. The frame period is measured on two frames when no
  // frame has told it yet, and the fresh noise when the plan chooses its
  // frames and it is not known yet, where the head is free.
  std::shared_ptr<Lease> lease;
  if (!head_->FramePeriodS() || (plan.ChoosesFrames() && fresh_sigma_px_ == 0)) {
    if (auto l = head_->Acquire({Activity::kCapture, 0}))
      lease = std::make_shared<Lease>(std::move(*l));
  }
  // Without the head (a job holds it) nothing waits for the hardware: the
  // plan is made at once, beside the job, from what is known.
  On(
      lease ? worker_ : planning_,
      [this, plan, lease, estimate = std::move(*estimate)]() -> Result<json> {
        for (int k = 0; lease && !head_->FramePeriodS() && k < 2; ++k) {
          if (!head_->FrameAfter(*lease, drivers::MonotonicNowNs(), std::chrono::seconds(2))) break;
        }
        const drivers::Steps start = head_->State().steps;
        auto planned = PlanNow(estimate, start, plan, lease.get());
        if (!planned) return planned.error();
        KeepAnswered(estimate, start, plan, *planned);
        planned->json["estimate"] = {{"paper_sequence_run", false},
                                     {"calibration", estimate.created}};
        return planned->json;
      },
      std::move(done));
}

}  // namespace pthead::daemon
