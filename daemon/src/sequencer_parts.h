// The parts of the sequencer its two files share (sequencer.cc: the chart's
// runs; sequencer_scene.cc: the scene's): a run's captures, its stages and
// its return to the start.
#pragma once

#include <chrono>
#include <filesystem>
#include <functional>
#include <future>
#include <string>
#include <thread>
#include <vector>

#include "pthead/daemon/sequencer.h"
#include "pthead/report/report.h"

namespace pthead::daemon::sequencer_parts {

// "view 1 (2 of 3)": views are numbered from 0 wherever a user reads them,
// as their files (view-1.png) and session.json's views are.
std::string ViewName(int k, int views);

// The views' PNGs, encoded while the head moved.
Result<std::vector<std::string>> Encoded(std::vector<std::future<Result<std::string>>>& pngs);

// The report written into the session's `partial` folder, as Store::SaveSession
// writes it; its index where it will be, in `folder`.
ReportOutcome WriteReport(const report::Report& r, const std::filesystem::path& partial,
                          const std::filesystem::path& folder);

// The mean of a view's frames, in the first's type.
cv::Mat MeanImage(const std::vector<cv::Mat>& images);

// Saves a run's session with its calibration and report inside it (as
// calibration.list and calibration.use find them): sets out.calibration's
// session, out.report and out.session. `report` is drawn once the
// calibration knows its session.
Status SaveCalibrationSession(
    const Store& store, const calib::Session& session, const std::vector<std::string>& pngs,
    const std::function<report::Report(const calib::CalibrationFile&)>& report,
    SequenceResult& out);

}  // namespace pthead::daemon::sequencer_parts

namespace pthead::daemon {

struct Sequencer::Captured {
  calib::Session session;
  std::vector<cv::Mat> images;
  std::vector<std::future<Result<std::string>>> pngs;  // images[k] encoded
  std::vector<std::future<Result<std::vector<Eigen::Vector2d>>>> detections;
  std::vector<std::future<Result<calib::ViewFeatures>>> features;  // a scene's
  std::vector<double> vision_settles_ms;                           // of the views after a move
};

class Sequencer::StageCounter {
 public:
  StageCounter(const OnProgress& progress, int stages, const std::atomic<bool>& cancel)
      : progress_(progress), stages_(stages), cancel_(cancel) {}
  // Reports the next stage, then checks for a cancel.
  Status Next(const std::string& what) {
    Report(what);
    return Check(what);
  }
  // Reports the next stage without the check: the return goes on after a cancel.
  void Report(const std::string& what) { progress_({++stage_, stages_, what}); }
  // The one check: kCancelled ("cancelled while <during>") once a cancel came.
  [[nodiscard]] Status Check(const std::string& during) const {
    if (cancel_) return Cancelled(during);
    return {};
  }
  // Sleeps `ms`, checking as it goes.
  [[nodiscard]] Status Sleep(int ms, const std::string& during) const {
    const auto end = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
    while (std::chrono::steady_clock::now() < end) {
      if (Status s = Check(during); !s) return s;
      std::this_thread::sleep_for(std::min<std::chrono::steady_clock::duration>(
          std::chrono::milliseconds(5), end - std::chrono::steady_clock::now()));
    }
    return Check(during);
  }

 private:
  const OnProgress& progress_;
  const int stages_;
  const std::atomic<bool>& cancel_;
  int stage_ = 0;
};

// A run's common ends: whatever happens, the head goes back to where it
// started (unless the daemon is stopping); a failure or cancel stops it first.
class Sequencer::Returner {
 public:
  Returner(Head& head, const Lease& lease, drivers::Steps start, const std::atomic<bool>& stay)
      : head_(head), lease_(lease), start_(start), stay_(stay) {}
  Error Fail(Error error) {
    (void)head_.Stop();
    if (!stay_) {
      head_.Resume(lease_);  // this stop's, and a cancel's
      auto back = head_.Move(lease_, start_, true);
      if (!back)
        return error.With("and returning to the start failed too (" + back.error().message + ")");
    }
    return error;
  }
  // Sets off back to the start without waiting.
  Status Begin() {
    begun_ = std::chrono::steady_clock::now();
    if (auto back = head_.Move(lease_, start_, false); !back) {
      return back.error().With("starting the return to the start");
    }
    return {};
  }
  // Waits until it is back; kCancelled when a stop came in between.
  Status Arrived() {
    auto back = head_.AwaitStopped(lease_);
    if (!back) return back.error().With("returning to the start");
    return {};
  }
  [[nodiscard]] double SecondsSinceBegin() const {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - begun_).count();
  }

 private:
  Head& head_;
  const Lease& lease_;
  const drivers::Steps start_;
  const std::atomic<bool>& stay_;
  std::chrono::steady_clock::time_point begun_;
};

}  // namespace pthead::daemon
