#include "pthead/daemon/sequencer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <future>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "pthead/calib/compare.h"
#include "pthead/calib/detect.h"
#include "pthead/calib/images.h"
#include "pthead/calib/kinematics.h"
#include "pthead/daemon/planner.h"
#include "pthead/daemon/threads.h"
#include "pthead/image/codec.h"
#include "pthead/json_io.h"
#include "pthead/report/report.h"
#include "sequencer_parts.h"

namespace pthead::daemon {

namespace fs = std::filesystem;
using drivers::Steps;

int SequenceStages(int views) { return 2 * views - 1 + 3; }
int VerifyStages(int views) { return 2 * views + 3; }

Error Cancelled(const std::string& during) {
  return MakeError(ErrorCode::kCancelled, "cancelled while " + during);
}

std::vector<std::string> LensWarnings(const std::map<std::string, double>& calibrated,
                                      const Result<drivers::LensState>& now) {
  std::vector<std::string> warnings;
  if (calibrated.empty()) return warnings;
  if (!now) {
    warnings.push_back("the lens could not be read to compare it with the calibration's (" +
                       now.error().message + ")");
    return warnings;
  }
  auto number = [](double v) { return json_io::NumberText(v); };
  for (const auto& entry : calibrated) {
    const std::string& what = entry.first;
    const double then = entry.second;
    const auto found = std::find_if(now->begin(), now->end(),
                                    [&](const drivers::LensSetting& l) { return l.what == what; });
    if (found == now->end()) {
      warnings.push_back("the calibration was made with the lens's " + what + " at " +
                         number(then) + ", and the camera reports no " + what +
                         " now: if the lens was changed, calibrate again");
    } else if (found->value != then) {
      warnings.push_back("the lens's " + what + " (" + found->control + ") is " +
                         number(found->value) + ", and the calibration was made at " +
                         number(then) + ": a " + what +
                         " changes the focal length and the distortion; set it back or "
                         "calibrate again");
    }
  }
  return warnings;
}

}  // namespace pthead::daemon

namespace pthead::daemon::sequencer_parts {

namespace fs = std::filesystem;

// "view 1 (2 of 3)": views are numbered from 0 wherever a user reads them,
// as their files (view-1.png) and session.json's views are.
std::string ViewName(int k, int views) {
  return "view " + std::to_string(k) + " (" + std::to_string(k + 1) + " of " +
         std::to_string(views) + ")";
}

// The views' PNGs, encoded while the head moved.
Result<std::vector<std::string>> Encoded(std::vector<std::future<Result<std::string>>>& pngs) {
  std::vector<std::string> out;
  for (size_t k = 0; k < pngs.size(); ++k) {
    auto png = pngs[k].get();
    if (!png) return png.error().With("encoding view " + std::to_string(k));
    out.push_back(std::move(*png));
  }
  return out;
}

// The report written into the session's `partial` folder, as Store::SaveSession
// writes it; its index where it will be, in `folder`.
ReportOutcome WriteReport(const report::Report& r, const fs::path& partial,
                          const fs::path& folder) {
  auto index = report::Write(r, partial / "report");
  if (!index) return {{}, "the report was not written: " + index.error().message};
  return {folder / "report" / "index.html", {}};
}

// The mean of a view's frames, in the first's type.
cv::Mat MeanImage(const std::vector<cv::Mat>& images) {
  if (images.size() == 1) return images[0];
  cv::Mat sum = cv::Mat::zeros(images[0].size(), CV_64FC(images[0].channels()));
  for (const cv::Mat& image : images) cv::accumulate(image, sum);
  cv::Mat mean;
  sum.convertTo(mean, images[0].type(), 1.0 / static_cast<double>(images.size()));
  return mean;
}

Status SaveCalibrationSession(
    const Store& store, const calib::Session& session, const std::vector<std::string>& pngs,
    const std::function<report::Report(const calib::CalibrationFile&)>& report,
    SequenceResult& out) {
  Status kept;
  auto folder =
      store.SaveSession(session, pngs, {}, [&](const fs::path& partial, const fs::path& named) {
        out.calibration.session = fs::relative(named, store.dir()).string();
        kept = calib::WriteCalibration(out.calibration, partial / "calibration.json");
        out.report = WriteReport(report(out.calibration), partial, named);
      });
  if (!folder) return folder.error();
  if (!kept) return kept.error().With("keeping the calibration in its session");
  out.session = *folder;
  return {};
}

}  // namespace pthead::daemon::sequencer_parts

namespace pthead::daemon {

using sequencer_parts::Encoded;
using sequencer_parts::MeanImage;
using sequencer_parts::SaveCalibrationSession;
using sequencer_parts::ViewName;
using sequencer_parts::WriteReport;

std::map<std::string, double> Sequencer::LensNow(const Lease& lease,
                                                 std::vector<std::string>* warnings) {
  std::map<std::string, double> lens;
  if (auto reported = head_.Lens(lease); reported) {
    for (const drivers::LensSetting& l : *reported) lens[l.what] = l.value;
  } else {
    warnings->push_back("the lens could not be read (" + reported.error().message +
                        "): the calibration records no camera.lens");
  }
  return lens;
}

drivers::Steps Sequencer::ApproachSteps(double approach_deg) const {
  if (approach_deg <= 0) return {};
  return head_.StepsFromDegrees(approach_deg, approach_deg);
}

Result<Steps> Sequencer::MoveTo(const Lease& lease, const Steps& here, const Steps& target,
                                const Steps& approach) {
  // Backlash: come up to the target on an axis that would come down (and on
  // both at the first view, where the head is), from no lower than the limit.
  const drivers::StepLimits limits = head_.Limits();
  const bool first = target == here;
  const Steps below{
      first || target.pan < here.pan ? std::max(limits.pan_min, target.pan - approach.pan)
                                     : target.pan,
      first || target.tilt < here.tilt ? std::max(limits.tilt_min, target.tilt - approach.tilt)
                                       : target.tilt};
  if (below != target && approach != Steps{}) {
    if (auto moved = head_.Move(lease, below, true); !moved) return moved.error();
  }
  if (target == here && approach == Steps{}) return target;
  return head_.Move(lease, target, true);
}

Status Sequencer::CaptureViews(const Lease& lease, Steps here, const Shots& shots,
                               StageCounter& stages, const std::string& then, Returner& returner,
                               Captured& out) {
  out.session.created = pthead::NowIso8601();
  out.session.chart = chart_;
  out.session.pan_step_deg = head_.Resolution().pan_deg;
  out.session.tilt_step_deg = head_.Resolution().tilt_deg;
  const CaptureSpec& capture = shots.capture;
  out.session.frames_per_view = capture.frames_per_view;
  const int views = static_cast<int>(shots.targets.size());
  const Steps approach_steps = ApproachSteps(capture.approach_deg);
  const bool approach = approach_steps != Steps{};
  for (int k = 0; k < views; ++k) {
    const Steps& target = shots.targets[static_cast<size_t>(k)];
    const std::string view = ViewName(static_cast<int>(k), static_cast<int>(views));
    const bool move = here != target || approach;
    if (move) {
      const std::string moving = "moving to " + view;
      if (Status s = here != target ? stages.Next(moving) : stages.Check(moving); !s) return s;
      auto moved = MoveTo(lease, here, target, approach_steps);
      if (!moved) {
        if (Status s = stages.Check(moving); !s) return s;
        return moved.error().With(moving);
      }
      here = *moved;
    }
    double settled_ms = 0;
    std::optional<double> seen_ms;
    auto captured = SettleAndCapture(lease, capture, stages, view, move, &settled_ms, &seen_ms);
    if (!captured) return captured.error();
    std::vector<cv::Mat> images = std::move(*captured);
    if (seen_ms && move) out.vision_settles_ms.push_back(*seen_ms);
    auto reached = head_.Position(lease);
    if (!reached) return reached.error().With("reading the position at " + view);
    if (k == 0) out.session.image_size = {images[0].cols, images[0].rows};
    calib::SessionView sv;
    sv.pan_steps = reached->pan;
    sv.tilt_steps = reached->tilt;
    sv.image = "view-" + std::to_string(k) + ".png";
    sv.settle_ms = settled_ms;
    out.session.views.push_back(sv);
    out.images.push_back(images[0]);
    // Encode and detect while the head moves on.
    out.pngs.push_back(std::async(std::launch::async, [image = images[0]] {
      LowerThisThreadsPriority();
      return image::EncodePng(image);
    }));
    if (shots.features) {
      out.features.push_back(
          std::async(std::launch::async, [images = std::move(images), o = *shots.features] {
            LowerThisThreadsPriority();
            return calib::DetectFeatures(MeanImage(images), o);
          }));
      continue;
    }
    out.detections.push_back(
        std::async(std::launch::async, [images = std::move(images), c = chart_] {
          LowerThisThreadsPriority();
          return calib::DetectChessboardAveraged(images, c.cols, c.rows);
        }));
  }
  // The return overlaps with the detection and what follows it.
  stages.Report(then);
  if (Status s = returner.Begin(); !s) return s;
  if (shots.features) return stages.Check(then);
  if (Status s = Detected(out, shots.min_margin_px); !s) return s;
  return stages.Check(then);
}

Result<std::vector<cv::Mat>> Sequencer::SettleAndCapture(
    const Lease& lease, const CaptureSpec& capture, StageCounter& stages, const std::string& view,
    bool moved, double* settled_ms, std::optional<double>* vision_settle_ms) {
  // Settled: the head may still ring from a move just before the run too.
  std::vector<cv::Mat> images;
  std::int64_t after = 0;  // each frame exposed after the settle, and after the one before
  if (capture.settle.vision) {
    auto settled = SettleSeen(lease, capture, stages, view);
    if (!settled) return settled.error();
    *settled_ms = settled->ms;
    *vision_settle_ms = settled->ms;
    after = settled->frame.exposure_start_ns + 1;
    images.push_back(settled->frame.image);
  } else {
    const std::int64_t since_ms =
        moved ? 0 : (drivers::MonotonicNowNs() - head_.LastMotionEndNs()) / 1'000'000;
    *settled_ms = static_cast<double>(std::max<std::int64_t>(0, capture.settle_ms - since_ms));
    if (Status s = stages.Sleep(static_cast<int>(*settled_ms), "settling at " + view); !s) {
      return s.error();
    }
    after = drivers::MonotonicNowNs();
  }
  const std::string capturing = "capturing " + view;
  if (Status s = stages.Next(capturing); !s) return s.error();
  for (int f = static_cast<int>(images.size()); f < capture.frames_per_view; ++f) {
    if (Status s = stages.Check(capturing); !s) return s.error();
    auto frame =
        head_.FrameAfter(lease, after, std::chrono::milliseconds(capture.frame_timeout_ms));
    if (!frame) {
      return frame.error().With(
          "capturing " + view +
          (capture.frames_per_view > 1 ? ", frame " + std::to_string(f + 1) : ""));
    }
    after = frame->exposure_start_ns + 1;
    images.push_back(frame->image);
  }
  return images;
}

Result<Sequencer::Settled> Sequencer::SettleSeen(const Lease& lease, const CaptureSpec& capture,
                                                 const StageCounter& stages,
                                                 const std::string& view) {
  // From the move's end, or from now at a view the head was already still at.
  const std::int64_t moved_ns = head_.LastMotionEndNs();
  const std::int64_t from_ns = std::max(moved_ns, drivers::MonotonicNowNs());
  std::int64_t after = moved_ns;
  std::optional<std::vector<Eigen::Vector2d>> previous;
  int still = 0;  // frames in a row that agree with the one before
  for (;;) {
    if (Status s = stages.Check("settling at " + view); !s) return s.error();
    auto frame =
        head_.FrameAfter(lease, after, std::chrono::milliseconds(capture.frame_timeout_ms));
    if (!frame) return frame.error().With("settling at " + view);
    after = frame->exposure_start_ns + 1;
    const double ms =
        1e-6 * static_cast<double>(std::max<std::int64_t>(0, frame->exposure_start_ns - from_ns));
    // Followed from the frame before where it can be (a fraction of a
    // millisecond), else detected anew (tens of milliseconds: frames go by).
    auto corners = calib::FollowChessboard(frame->image, previous ? &*previous : nullptr,
                                           chart_.cols, chart_.rows);
    if (corners && previous && corners->size() == previous->size()) {
      // A ringing head moves the whole image: the corners' mean shift (each
      // corner's own noise, some 0.03 px, averages out of it).
      Eigen::Vector2d shift = Eigen::Vector2d::Zero();
      for (size_t i = 0; i < corners->size(); ++i) shift += (*corners)[i] - (*previous)[i];
      shift /= static_cast<double>(corners->size());
      still = shift.norm() <= capture.settle.px ? still + 1 : 0;
      // Two pairs in a row: frames a ring's half period apart can agree by
      // chance (12 Hz seen at 30 frames a second), three cannot.
      if (still == 2) return Settled{std::move(*frame), ms};
    } else {
      still = 0;
    }
    // As settled as it gets.
    if (ms >= capture.settle.max_ms) return Settled{std::move(*frame), ms};
    previous = corners ? std::optional(std::move(*corners)) : std::nullopt;
  }
}

Status Sequencer::CheckChart() const {
  if (chart_.type != calib::Chart::Type::kChessboard) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the daemon detects a chessboard, and the config's chart is a points chart");
  }
  return {};
}

Status Sequencer::Detected(Captured& captured, double min_margin_px) {
  const std::vector<Eigen::Vector3d> world = chart_.WorldPoints();
  const size_t views = captured.detections.size();
  // Every detection is waited for, even after a failure: none outlives the run.
  Status status;
  for (size_t k = 0; k < views; ++k) {
    auto corners = captured.detections[k].get();
    if (!status) continue;
    const std::string view = ViewName(static_cast<int>(k), static_cast<int>(views));
    if (!corners) {
      status = MakeError(ErrorCode::kChartNotFound,
                         "chart not found in " + view + ": " + corners.error().message);
      continue;
    }
    if (min_margin_px > 0 && k > 0) {  // view 0 is where the head was, not planned
      auto margin = calib::ChartMarginPx(chart_, *corners, captured.session.image_size);
      if (!margin) {
        status = margin.error().With(view);
        continue;
      }
      if (*margin < min_margin_px) {
        char text[160];
        std::snprintf(
            text, sizeof text,
            "the chart in %s %s %.1f px %s the image's edge, and a planned view must keep it "
            "at least %.0f px inside",
            view.c_str(), *margin < 0 ? "reaches" : "comes within", std::abs(*margin),
            *margin < 0 ? "past" : "of", min_margin_px);
        status = MakeError(ErrorCode::kDegenerate,
                           std::string(text) +
                               ": the estimate the plan came from is off; calibrate with the "
                               "paper's sequence, then plan again");
        continue;
      }
    }
    captured.session.views[k].points = *corners;
    captured.session.views[k].world = world;
  }
  return status;
}

calib::CalibrationFile Sequencer::Calibration(const Lease& lease, const SequenceSpec& spec,
                                              const calib::Problem& problem,
                                              calib::Solution solution) {
  const calib::ImageSize size = problem.image_size;
  calib::CalibrationFile c;
  // The lens as the views were taken with it, for verify and point to compare.
  c.lens = LensNow(lease, &solution.report.warnings);
  c.created = pthead::NowIso8601();
  c.image_size = size;
  c.frames_per_view = spec.frames_per_view;
  c.predicted_stddev = spec.predicted;
  calib::Quality quality = calib::AssessQuality(solution, size, spec.quality);
  // Planned views, 6 or more: cross-validated on their halves.
  if (spec.predicted && problem.views.size() >= 6) {
    auto halves = calib::CompareHalves(problem, spec.solve, calib::CompareOptionsOf(spec.quality));
    if (halves) calib::WithHalves(*halves, &quality);
    c.halves = calib::HalvesToJson(halves);
  }
  c.quality = calib::ToJson(quality);
  c.solution = std::move(solution);
  return c;
}

Result<SequenceResult> Sequencer::Run(const Lease& lease, const SequenceSpec& spec,
                                      const OnProgress& progress, const std::atomic<bool>& cancel,
                                      const std::atomic<bool>& stay) {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = CheckChart(); !s) return s.error();
  auto start = head_.Position(lease);
  if (!start) return start.error().With("reading the start position");
  // The targets: each motion from the view before it.
  std::vector<Steps> targets = {*start};
  for (const Motion& m : spec.motions) {
    const Steps& prev = targets.back();
    const drivers::Steps d = head_.StepsFromDegrees(m.pan_deg, m.tilt_deg);
    targets.push_back({prev.pan + d.pan, prev.tilt + d.tilt});
  }
  const int views = static_cast<int>(targets.size());
  for (int k = 0; k < views; ++k) {
    if (Status s = head_.CheckLimits(targets[static_cast<size_t>(k)]); !s) {
      return s.error().With("view " + std::to_string(k) + " of the sequence");
    }
  }
  StageCounter stages(progress, SequenceStages(views), cancel);

  Captured captured;
  const calib::Session& session = captured.session;
  Returner returner(head_, lease, *start, stay);
  const Shots shots{targets, spec, spec.min_margin_px, std::nullopt};  // the chart
  if (Status s = CaptureViews(lease, *start, shots, stages, "solving", returner, captured); !s) {
    return returner.Fail(s.error());
  }
  auto problem = calib::BuildProblem(session, fs::path());
  if (!problem) return returner.Fail(problem.error().With("building the problem"));
  auto solution = calib::Solve(*problem, spec.solve);
  if (!solution) {
    return returner.Fail(
        MakeError(ErrorCode::kNoConvergence, "the solve failed: " + solution.error().message));
  }
  if (Status s = stages.Next("saving the session"); !s) return returner.Fail(s.error());
  auto pngs = Encoded(captured.pngs);
  if (!pngs) return returner.Fail(pngs.error());
  SequenceResult out;
  out.calibration = Calibration(lease, spec, *problem, std::move(*solution));
  if (Status s = SaveCalibrationSession(
          store_, session, *pngs,
          [&](const calib::CalibrationFile& c) {
            return report::CalibrationReport(c, *problem, chart_, captured.images);
          },
          out);
      !s) {
    return returner.Fail(s.error());
  }
  if (const std::vector<double>& ms = captured.vision_settles_ms; !ms.empty()) {
    out.vision_settle_ms =
        std::accumulate(ms.begin(), ms.end(), 0.0) / static_cast<double>(ms.size());
  }
  return MakeCurrent(returner, stages, t0, std::move(out));
}

Result<SequenceResult> Sequencer::MakeCurrent(Returner& returner, StageCounter& stages,
                                              std::chrono::steady_clock::time_point t0,
                                              SequenceResult out) {
  const double processed = returner.SecondsSinceBegin();
  // The calibration becomes current only once the whole run has succeeded.
  stages.Report("returning to the start");
  if (Status s = returner.Arrived(); !s) return returner.Fail(s.error());
  const auto saving = std::chrono::steady_clock::now();
  if (Status s = store_.SaveCalibration(out.calibration); !s) return s.error();
  out.finish_seconds =
      processed + std::chrono::duration<double>(std::chrono::steady_clock::now() - saving).count();
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

Result<std::vector<Steps>> Sequencer::PlanVerifyTargets(const VerifySpec& spec,
                                                        const calib::CalibrationFile& calibration,
                                                        const calib::PointingModel& model) {
  std::vector<calib::PanTilt> used;
  for (const auto& a : calibration.solution.pan_tilt) {
    if (!a) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "the calibration has a view without pan and tilt angles (a general "
                       "robot's): it cannot be verified on the head");
    }
    used.push_back(*a);
  }
  auto range = RangeOf(head_, spec.approach_deg);
  if (!range) return range.error().With("planning the views");
  calib::PlanOptions plan;
  plan.views = spec.views;
  auto poses = calib::PlanVerifyPoses(model, chart_, calibration.image_size, *range, used, plan);
  if (!poses) return poses.error().With("planning the views");
  std::vector<Steps> targets;
  for (const calib::PanTilt& p : *poses) {
    targets.push_back(
        head_.StepsFromDegrees(calib::RadToDeg(p.pan_rad), calib::RadToDeg(p.tilt_rad)));
    if (Status s = head_.CheckLimits(targets.back()); !s) return s.error().With("planning");
  }
  return targets;
}

Result<VerifyResult> Sequencer::Verify(const Lease& lease, const VerifySpec& spec,
                                       const calib::CalibrationFile& calibration,
                                       const OnProgress& progress, const std::atomic<bool>& cancel,
                                       const std::atomic<bool>& stay) {
  const auto t0 = std::chrono::steady_clock::now();
  if (Status s = CheckChart(); !s) return s.error();
  const calib::Solution& solution = calibration.solution;
  const calib::PointingModel model = calib::PointingModelOf(solution);
  auto start = head_.Position(lease);
  if (!start) return start.error().With("reading the start position");
  auto targets = PlanVerifyTargets(spec, calibration, model);
  if (!targets) return targets.error();

  StageCounter stages(progress, VerifyStages(spec.views), cancel);
  Captured captured;
  const calib::Session& session = captured.session;
  Returner returner(head_, lease, *start, stay);
  const Shots shots{*targets, spec, 0, std::nullopt};  // the chart
  if (Status s = CaptureViews(lease, *start, shots, stages, "verifying", returner, captured); !s) {
    return returner.Fail(s.error());
  }
  if (session.image_size.width != calibration.image_size.width ||
      session.image_size.height != calibration.image_size.height) {
    return returner.Fail(MakeError(
        ErrorCode::kInvalidArgument,
        "the camera delivers " + std::to_string(session.image_size.width) + "x" +
            std::to_string(session.image_size.height) + " images, and the calibration is of " +
            std::to_string(calibration.image_size.width) + "x" +
            std::to_string(calibration.image_size.height) + ": calibrate again"));
  }
  std::vector<calib::VerifyView> views;
  for (const calib::SessionView& v : session.views) {
    views.push_back({*calib::PanTiltOf(session, v), v.world, v.points});
  }
  auto verification = calib::Verify(model, solution.report.image_sigma_px, views, spec.tolerance);
  if (!verification) return returner.Fail(verification.error());

  if (Status s = stages.Next("saving the session"); !s) return returner.Fail(s.error());
  VerifyResult out;
  out.verification = *verification;
  out.warnings = LensWarnings(calibration.lens, head_.Lens(lease));
  nlohmann::json document = calib::ToJson(*verification);
  document["calibration"] = calibration.created;
  document["warnings"] = out.warnings;
  auto pngs = Encoded(captured.pngs);
  if (!pngs) return returner.Fail(pngs.error());
  auto folder = store_.SaveSession(
      session, *pngs, {{"verification.json", document.dump(2) + "\n"}},
      [&](const fs::path& partial, const fs::path& named) {
        out.report = WriteReport(
            report::VerificationReport(*verification, calibration, views, chart_, captured.images),
            partial, named);
      });
  if (!folder) return returner.Fail(folder.error());
  out.session = *folder;
  for (const calib::SessionView& v : session.views) out.images.push_back(v.image);

  stages.Report("returning to the start");
  if (Status s = returner.Arrived(); !s) return returner.Fail(s.error());
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace pthead::daemon
