// The calibration sequencer: the paper's sequence (from where the head is,
// tilt +5 degrees, then pan +5 degrees) or any motion list. For each view:
// move, wait until the unit reports the move done and the settle time has
// passed, take a frame exposed after that instant, record the steps reached,
// and detect the chart (while the head moves on). Then solve, save the
// session and the calibration, and return the head to where it started.
//
// A failure names the step and the reason; a failed or cancelled run leaves
// the current calibration as it was, and the head stopped, then returned.
#pragma once

#include <atomic>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/calib/solver.h"
#include "pthead/daemon/head.h"
#include "pthead/daemon/store.h"

namespace pthead::daemon {

// A run: the config's sequence (SequenceConfig, where the defaults are),
// as a calibrate request may change it.
struct SequenceSpec {
  explicit SequenceSpec(const SequenceConfig& config)
      : motions(config.motions),
        settle_ms(config.settle_ms),
        frame_timeout_ms(config.frame_timeout_ms) {}
  std::vector<Motion> motions;
  int settle_ms;
  int frame_timeout_ms;
  calib::SolveOptions solve;
};

struct Progress {
  int step = 0;      // 1-based: the step now under way
  int steps = 0;     // of how many
  std::string what;  // "moving to view 2 of 3"
};

struct SequenceResult {
  calib::CalibrationFile calibration;
  std::filesystem::path session;  // its folder
  double seconds = 0;             // the whole run, the return included
};

// Threads: made and run on the service's worker thread; `progress` is
// called on it too. `cancel` and `stay` are set from the IO thread.
class Sequencer {
 public:
  using OnProgress = std::function<void(const Progress&)>;
  Sequencer(Head& head, const Store& store, calib::Chart chart)
      : head_(head), store_(store), chart_(std::move(chart)) {}

  // Runs the whole sequence under `lease`, on the service's worker thread.
  // `cancel` is polled between and during steps; `stay` (a stop, or the
  // daemon shutting down) skips the return to the start after a failure.
  Result<SequenceResult> Run(const Lease& lease, const SequenceSpec& spec,
                             const OnProgress& progress, const std::atomic<bool>& cancel,
                             const std::atomic<bool>& stay);

 private:
  Head& head_;
  const Store& store_;
  calib::Chart chart_;
};

// The steps of a run with `views` views: a capture for each, a move before
// each but the first, the solve, the save and the return.
int SequenceSteps(int views);

}  // namespace pthead::daemon
