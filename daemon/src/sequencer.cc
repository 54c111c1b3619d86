#include "pthead/daemon/sequencer.h"

#include <future>
#include <thread>

#include "pthead/calib/detect.h"
#include "pthead/daemon/threads.h"

namespace pthead::daemon {

namespace fs = std::filesystem;
using drivers::Steps;

int SequenceSteps(int views) { return 2 * views - 1 + 3; }

namespace {

// Sleeps `ms`, waking early on a cancel; kCancelled then.
Status SleepUnlessCancelled(int ms, const std::atomic<bool>& cancel) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (std::chrono::steady_clock::now() < end) {
    if (cancel) return MakeError(ErrorCode::kCancelled, "cancelled");
    std::this_thread::sleep_for(std::min<std::chrono::steady_clock::duration>(
        std::chrono::milliseconds(5), end - std::chrono::steady_clock::now()));
  }
  return {};
}

}  // namespace

Result<SequenceResult> Sequencer::Run(const Lease& lease, const SequenceSpec& spec,
                                      const OnProgress& progress, const std::atomic<bool>& cancel,
                                      const std::atomic<bool>& stay) {
  const auto t0 = std::chrono::steady_clock::now();
  if (chart_.type != calib::Chart::Type::kChessboard) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the daemon detects a chessboard, and the config's chart is a points chart");
  }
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
  const int steps = SequenceSteps(views);
  int step = 0;
  auto report = [&](const std::string& what) { progress({++step, steps, what}); };

  calib::Session session;
  session.created = calib::NowIso8601();
  session.chart = chart_;
  session.pan_step_deg = head_.Resolution().pan_deg;
  session.tilt_step_deg = head_.Resolution().tilt_deg;
  std::vector<cv::Mat> images;
  std::vector<std::future<Result<std::vector<Eigen::Vector2d>>>> detections;
  SequenceResult out;

  // Whatever happens, leave the head where it started (unless the daemon is
  // stopping); a failure or cancel stops it first.
  auto finish = [&](Error error) -> Error {
    (void)head_.Stop();
    for (auto& d : detections) {
      if (d.valid()) d.wait();
    }
    if (!stay) {
      auto back = head_.Move(lease, *start, true);
      if (!back)
        return error.With("and returning to the start failed too (" + back.error().message + ")");
    }
    return error;
  };
  auto cancelled = [&](const std::string& during) {
    return MakeError(ErrorCode::kCancelled, "cancelled while " + during);
  };

  for (int k = 0; k < views; ++k) {
    const Steps& target = targets[static_cast<size_t>(k)];
    const std::string view = "view " + std::to_string(k + 1) + " of " + std::to_string(views);
    if (k == 0) {
      // The head may still ring from a move just before the run.
      const std::int64_t since_ms =
          (drivers::MonotonicNowNs() - head_.LastMotionEndNs()) / 1'000'000;
      if (since_ms < spec.settle_ms &&
          !SleepUnlessCancelled(spec.settle_ms - static_cast<int>(since_ms), cancel)) {
        return finish(cancelled("settling at " + view));
      }
    } else {
      report("moving to " + view);
      if (cancel) return finish(cancelled("moving to " + view));
      const std::uint64_t stops = head_.Stops();
      auto moved = head_.Move(lease, target, true);
      if (!moved) {
        if (cancel || head_.Stops() != stops) return finish(cancelled("moving to " + view));
        return finish(moved.error().With("moving to " + view));
      }
      if (!SleepUnlessCancelled(spec.settle_ms, cancel)) {
        return finish(cancelled("settling at " + view));
      }
    }
    report("capturing " + view);
    if (cancel) return finish(cancelled("capturing " + view));
    const std::int64_t settled = drivers::MonotonicNowNs();
    auto frame = head_.FrameAfter(lease, settled, std::chrono::milliseconds(spec.frame_timeout_ms));
    if (!frame) return finish(frame.error().With("capturing " + view));
    auto reached = head_.Position(lease);
    if (!reached) return finish(reached.error().With("reading the position at " + view));
    if (k == 0) session.image_size = {frame->image.cols, frame->image.rows};
    calib::SessionView sv;
    sv.pan_steps = reached->pan;
    sv.tilt_steps = reached->tilt;
    sv.image = "view-" + std::to_string(k) + ".png";
    session.views.push_back(sv);
    images.push_back(frame->image);
    // Detect while the head moves on.
    detections.push_back(std::async(std::launch::async, [img = frame->image, c = chart_] {
      LowerThisThreadsPriority();
      return calib::DetectChessboard(calib::ToGrey8(img), c.cols, c.rows);
    }));
  }

  // The return overlaps with the solve.
  report("solving");
  const std::uint64_t stops_before_return = head_.Stops();
  if (auto back = head_.Move(lease, *start, false); !back) {
    return finish(back.error().With("starting the return to the start"));
  }
  const std::vector<Eigen::Vector3d> world = chart_.WorldPoints();
  for (int k = 0; k < views; ++k) {
    auto corners = detections[static_cast<size_t>(k)].get();
    if (!corners) {
      return finish(MakeError(ErrorCode::kChartNotFound,
                              "chart not found in view " + std::to_string(k + 1) + " of " +
                                  std::to_string(views) + ": " + corners.error().message));
    }
    session.views[static_cast<size_t>(k)].points = *corners;
    session.views[static_cast<size_t>(k)].world = world;
  }
  if (cancel) return finish(cancelled("solving"));
  auto problem = calib::BuildProblem(session, fs::path());
  if (!problem) return finish(problem.error().With("building the problem"));
  auto solution = calib::Solve(*problem, spec.solve);
  if (!solution) {
    return finish(
        MakeError(ErrorCode::kNoConvergence, "the solve failed: " + solution.error().message));
  }

  report("saving the session");
  if (cancel) return finish(cancelled("saving"));
  auto folder = store_.SaveSession(session, images);
  if (!folder) return finish(folder.error());
  out.session = *folder;

  // The calibration becomes current only once the whole run has succeeded.
  report("returning to the start");
  auto back = head_.AwaitStopped(lease);
  if (!back) return finish(back.error().With("returning to the start"));
  if (head_.Stops() != stops_before_return) return finish(cancelled("returning to the start"));
  out.calibration.created = calib::NowIso8601();
  out.calibration.image_size = session.image_size;
  out.calibration.solution = *solution;
  out.calibration.session = fs::relative(*folder, store_.dir()).string();
  if (Status s = store_.SaveCalibration(out.calibration); !s) return s.error();
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace pthead::daemon
