// The calibration sequencer: the paper's sequence (from where the head is,
// tilt +5 degrees, then pan +5 degrees) or any motion list, and the verify
// run's planned views (calib/verify.h). For each view:
// move, wait until the unit reports the move done and the settle time has
// passed, take a frame exposed after that instant, record the steps reached,
// and detect the chart (while the head moves on). Then solve, save the
// session and the calibration, and return the head to where it started.
//
// A failure names the step and the reason; a failed or cancelled run leaves
// the current calibration as it was, and the head stopped, then returned.
#pragma once

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/calib/quality.h"
#include "pthead/calib/scene.h"
#include "pthead/calib/scene_check.h"
#include "pthead/calib/solver.h"
#include "pthead/calib/verify.h"
#include "pthead/daemon/head.h"
#include "pthead/daemon/store.h"

namespace pthead::daemon {

// How a view is left to settle after a move (config.h: sequence.settle):
// settle_ms, or (vision) until the chart stops moving in the image.
struct SettleSpec {
  explicit SettleSpec(const SequenceConfig& config)
      : vision(config.settle == "vision"), px(config.settle_px), max_ms(config.settle_max_ms) {}
  bool vision;
  double px;
  int max_ms;
};

// How each view of a run is reached and captured: the config's sequence
// (SequenceConfig, where the defaults are), as a request may change it.
struct CaptureSpec {
  explicit CaptureSpec(const SequenceConfig& config)
      : settle_ms(config.settle_ms),
        settle(config),
        frame_timeout_ms(config.frame_timeout_ms),
        frames_per_view(config.frames_per_view) {}
  int settle_ms;
  SettleSpec settle;
  int frame_timeout_ms;
  int frames_per_view;
  double approach_deg = 0;  // 0: straight moves (config.h: sequence.approach)
};

// A calibration run.
struct SequenceSpec : CaptureSpec {
  explicit SequenceSpec(const SequenceConfig& config)
      : CaptureSpec(config), motions(config.motions) {}
  std::vector<Motion> motions;
  double min_margin_px = 0;  // each view's chart this far inside the image (0: unchecked)
  calib::SolveOptions solve;
  std::optional<calib::Uncertainty> predicted;  // a plan's, kept in the calibration
  calib::QualityOptions quality;                // the verdict's (config quality, the unit's range)
};

// A verify run: `views` new positions planned from the calibration (within
// the limits, the chart wholly in view, away from the calibration's views).
// frames_per_view: as the calibration verified averaged.
struct VerifySpec : CaptureSpec {
  explicit VerifySpec(const SequenceConfig& config) : CaptureSpec(config) {}
  int views = 4;
  double tolerance = calib::kDefaultVerifyTolerance;
};

// A cols x rows grid of views over +-span around where the head is.
struct SceneGrid {
  int cols = 5, rows = 5;
  double span_pan_deg = 20, span_tilt_deg = 20;
};

// A scene calibration (calib/scene.h): a grid of views, each reached from
// one side; the scene's start (the current calibration's, or the config's)
// and where its offset's length came from.
struct SceneSpec : CaptureSpec {
  explicit SceneSpec(const SequenceConfig& config) : CaptureSpec(config) {}
  SceneGrid grid;
  calib::SceneOptions scene;
  // Refused when more of the features seen at the start before the run
  // are gone from where they were at the return (something moved).
  double max_moved_share = 0.1;
  bool principal_at_centre = false;  // the start's (u0, v0): the first image's centre
  std::string offset_from;
  calib::QualityOptions quality;
};

// The poses a scene check revisits by default: a 2 x 2 grid over +-10 deg.
inline constexpr SceneGrid kSceneReferenceGrid{2, 2, 10, 10};

// A check without a chart (calib/scene_check.h) of a calibration: the
// scene at its reference's poses (`reference`, the reference's session
// folder, whose views say where) compared with what the reference saw
// there; or, with no reference, one recorded: the scene at a grid around
// where the head is. Each view reached from one side.
struct SceneVerifySpec : CaptureSpec {
  explicit SceneVerifySpec(const SequenceConfig& config) : CaptureSpec(config) {
    grid = kSceneReferenceGrid;
  }
  std::filesystem::path reference;  // empty: record one
  SceneGrid grid;                   // a new reference's
  calib::SceneOptions scene;        // its features, and how many a view needs
  calib::SceneCheckOptions check;
};

struct Progress {
  int stage = 0;     // 1-based: the stage now under way (the protocol's "step")
  int stages = 0;    // of how many
  std::string what;  // "moving to view 2 of 3"
};

// Where a run's report went (report/ in the session folder), or why it
// could not be written (which fails nothing else).
struct ReportOutcome {
  std::filesystem::path index;  // report/index.html; empty when it failed
  std::string error;
};

struct SequenceResult {
  calib::CalibrationFile calibration;
  std::filesystem::path session;  // its folder
  ReportOutcome report;
  double seconds = 0;  // the whole run, the return included
  // The run's work after its last frame, besides the return: from setting
  // off back to the start until the session and its report were written,
  // and writing calibration.json (which waits for the return).
  double finish_seconds = 0;
  // With the vision settle, its mean over the views after a move: from the
  // move's end to the settled frame's exposure.
  std::optional<double> vision_settle_ms;
  // A scene run's physical minimum (SceneRunSeconds), where the unit
  // reports its speeds.
  std::optional<double> minimum_seconds;
};

// A sentence for each lens setting that is not what it was when the
// calibration's views were taken (calibration.json camera.lens), naming the
// camera's control; none where the calibration recorded no lens.
std::vector<std::string> LensWarnings(const std::map<std::string, double>& calibrated,
                                      const Result<drivers::LensState>& now);

struct VerifyResult {
  calib::Verification verification;
  std::vector<std::string> warnings;  // LensWarnings
  std::vector<std::string> images;    // each view's, relative to the session folder
  std::filesystem::path session;      // its folder, verification.json in it
  ReportOutcome report;
  double seconds = 0;
};

struct SceneVerifyResult {
  std::optional<calib::SceneCheck> check;  // none when the run recorded a reference
  std::vector<int> features;               // per view
  std::vector<std::string> warnings;       // LensWarnings
  std::filesystem::path session;           // its folder, verification.json in it
  ReportOutcome report;                    // a check's (a reference has none)
  double seconds = 0;
};

// Threads: made and run on the service's worker thread; `progress` is
// called on it too. `cancel` and `stay` are set from the IO thread.
class Sequencer {
 public:
  using OnProgress = std::function<void(const Progress&)>;
  Sequencer(Head& head, const Store& store, calib::Chart chart)
      : head_(head), store_(store), chart_(std::move(chart)) {}

  // Runs the whole sequence under `lease`, on the service's worker thread.
  // `cancel` is polled between and during stages; `stay` (a stop, or the
  // daemon shutting down) skips the return to the start after a failure.
  Result<SequenceResult> Run(const Lease& lease, const SequenceSpec& spec,
                             const OnProgress& progress, const std::atomic<bool>& cancel,
                             const std::atomic<bool>& stay);
  // Calibrates on the scene the head sees (calib/scene.h): moves over the
  // spec's grid, captures each view (its frames averaged), finds its
  // features while the head moves on, solves, saves the session and the
  // calibration (`target` scene), and returns the head to where it started.
  // The refusals of calib::CalibrateScene, and the same failures, cancel and
  // stay as Run.
  Result<SequenceResult> RunScene(const Lease& lease, const SceneSpec& spec,
                                  const OnProgress& progress, const std::atomic<bool>& cancel,
                                  const std::atomic<bool>& stay);
  // Checks `calibration` without a chart (calib/scene_check.h), or records
  // its reference: moves to each pose, captures, finds the features,
  // matches them with the reference's (found again in its images), fits
  // the change, saves the session with its verification.json, and returns
  // the head to where it started. The same failures, cancel and stay as Run.
  Result<SceneVerifyResult> VerifyScene(const Lease& lease, const SceneVerifySpec& spec,
                                        const calib::CalibrationFile& calibration,
                                        const OnProgress& progress, const std::atomic<bool>& cancel,
                                        const std::atomic<bool>& stay);
  // Checks `calibration` on new views (calib/verify.h): plans them, moves to
  // each, captures and detects, predicts, saves the session with its
  // verification.json, and returns the head to where it started. The same
  // failures, cancel and stay as Run.
  Result<VerifyResult> Verify(const Lease& lease, const VerifySpec& spec,
                              const calib::CalibrationFile& calibration, const OnProgress& progress,
                              const std::atomic<bool>& cancel, const std::atomic<bool>& stay);

 private:
  // A run's calibration from its solution: the lens as the views were taken
  // with it (a warning where it cannot be read), the verdict, the spec's
  // frames and prediction, and for planned views (6 or more) the halves
  // compared; created now.
  calib::CalibrationFile Calibration(const Lease& lease, const SequenceSpec& spec,
                                     const calib::Problem& problem, calib::Solution solution);
  struct Captured;
  class Returner;  // takes the head back to the start: at the end, or after a failure
  // A run's stages, each reported in turn, and the one check for a cancel
  // (when a step begins, and within its waits).
  class StageCounter;
  // How views are taken.
  struct Shots {
    std::vector<drivers::Steps> targets;  // view 0 first
    const CaptureSpec& capture;
    double min_margin_px = 0;
    // The chart's corners found in each view, or, given these options (a
    // scene), its features found in the mean of its frames, left for the
    // caller to wait for.
    std::optional<calib::FeatureOptions> features;
  };
  // From `here`, moves to each target in turn (none where the head already
  // is: the first view of a calibration, unless it is approached), waits for
  // the settle, captures and starts the detection (which goes on while the
  // head moves on): `frames_per_view` frames a view, their corners averaged, the
  // first saved. Then reports the step `then`, sets off back to the start,
  // and waits for the detections.
  Status CaptureViews(const Lease& lease, drivers::Steps here, const Shots& shots,
                      StageCounter& stages, const std::string& then, Returner& returner,
                      Captured& out);
  // Moves to `target`, from below on each axis when `approach` says so;
  // the steps reached.
  Result<drivers::Steps> MoveTo(const Lease& lease, const drivers::Steps& here,
                                const drivers::Steps& target, const drivers::Steps& approach);
  // Waits for the detections and fills in each view's points; kDegenerate
  // when a view's chart (but view 0's, where the head was) comes nearer
  // the image's edge than `min_margin_px`.
  Status Detected(Captured& captured, double min_margin_px);
  // The vision settle: frames exposed after the last move's end until the
  // chart's corners have moved less than `capture.settle.px` (their mean
  // shift) between each of three frames in a row, or `settle.max_ms` since the
  // move. The last frame, and the milliseconds from the move's end (or, at
  // a view the head was already still at, from the call) to its exposure.
  struct Settled {
    drivers::Frame frame;
    double ms = 0;
  };
  // A run's end once its session is saved: back to the start, then `out`
  // made the current calibration; its seconds counted from t0.
  Result<SequenceResult> MakeCurrent(Returner& returner, StageCounter& stages,
                                     std::chrono::steady_clock::time_point t0, SequenceResult out);
  // A scene's grid around `start`, row by row, each row the other way
  // from the one before; kLimit naming the view beyond the limits.
  Result<std::vector<drivers::Steps>> SceneTargets(const SceneGrid& grid,
                                                   const drivers::Steps& start) const;
  // A scene check's poses: its reference's (read into *reference), or a
  // new reference's grid around `start`.
  Result<std::vector<drivers::Steps>> SceneVerifyTargets(const SceneVerifySpec& spec,
                                                         const drivers::Steps& start,
                                                         std::optional<calib::Session>* reference);
  // The features of `n` frames in a row, each exposed after `after_ns`
  // and after the one before: where the head is, for the scene's check
  // that nothing moved.
  Result<std::vector<calib::ViewFeatures>> FramesFeatures(const Lease& lease, const SceneSpec& spec,
                                                          int n, std::int64_t after_ns);
  // Once back at the start: the share of the features seen there before
  // the run (`before`, two frames in a row) that moved by the return,
  // against how many two frames in a row find again.
  Result<double> MovedShare(const Lease& lease, const SceneSpec& spec,
                            const std::vector<calib::ViewFeatures>& before, StageCounter& stages);
  // A scene calibration's first reference for its checks, from its own
  // views: of them, the nearest to each pose of kSceneReferenceGrid around
  // `start`, saved as verify {"target": "scene"} saves one it records.
  // Its folder.
  Result<std::filesystem::path> SaveSceneReference(const calib::Session& session,
                                                   const std::vector<std::string>& pngs,
                                                   const std::vector<calib::ViewFeatures>& features,
                                                   const std::string& created,
                                                   const drivers::Steps& start) const;
  // A scene's calibration from its solution, as Calibration does a chart's.
  calib::CalibrationFile SceneCalibration(const Lease& lease, const SceneSpec& spec,
                                          const calib::SceneCalibration& scene,
                                          const std::vector<calib::PanTilt>& angles);
  // Verify's views: planned within the limits from the model, away from the
  // poses the calibration used, on whole steps.
  Result<std::vector<drivers::Steps>> PlanVerifyTargets(const VerifySpec& spec,
                                                        const calib::CalibrationFile& calibration,
                                                        const calib::PointingModel& model);
  Result<Settled> SettleSeen(const Lease& lease, const CaptureSpec& capture,
                             const StageCounter& stages, const std::string& view);
  // A view's frames once the head is still (seen, or after the settle time;
  // `moved`: the head came here for it), each exposed after the one before;
  // *settled_ms the settle it took, *vision_settle_ms where it was seen.
  Result<std::vector<cv::Mat>> SettleAndCapture(const Lease& lease, const CaptureSpec& capture,
                                                StageCounter& stages, const std::string& view,
                                                bool moved, double* settled_ms,
                                                std::optional<double>* vision_settle_ms);
  drivers::Steps ApproachSteps(double approach_deg) const;
  // The lens' settings the camera reports (calibration.json camera.lens);
  // none, and a warning, when it cannot be read.
  std::map<std::string, double> LensNow(const Lease& lease, std::vector<std::string>* warnings);
  // kInvalidArgument unless the chart is a chessboard (what the daemon detects).
  Status CheckChart() const;

  Head& head_;
  const Store& store_;
  calib::Chart chart_;
};

// The stages of a run with `views` views: a capture for each, a move before
// each but the first, the solve, the save and the return.
int SequenceStages(int views);
// The stages of a verify run: a move and a capture for each view, the
// verification, the save and the return.
int VerifyStages(int views);
// kCancelled: "cancelled while <during>".
Error Cancelled(const std::string& during);

}  // namespace pthead::daemon
