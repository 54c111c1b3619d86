// The daemon's state folder (docs/files.md): the current calibration and
// every capture session, written atomically so that a restart, or a crash in
// the middle of a write, finds the previous state whole.
//
//   STATE_DIR/calibration.json        the current calibration
//   STATE_DIR/sessions/<time>/        one folder per calibration or verify
//                                     run: session.json, view-0.png, ...
//                                     (and a verify's verification.json)
//   STATE_DIR/captures/               frames saved by `capture`
//   STATE_DIR/last_job                the highest job number given out or
//                                     reserved
//   STATE_DIR/ptheadd.lock            the folder's lock
#pragma once

#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/result.h"

namespace pthead::daemon {

// Threads: every method is const and may be called from any thread at
// once (the IO thread: Current, LastJob, SaveLastJob, CapturePath; the
// worker: SaveSession, SaveCalibration, SaveImage, the writes that
// wait for the disk); what they share is the
// file system, and each write is atomic. Open runs at start-up, on main.
class Store {
 public:
  // Takes the folder's lock (STATE_DIR/ptheadd.lock, flock'ed and holding
  // the pid: kBusy naming the other daemon's pid when it is taken), creates
  // the folders if needed and removes what an unfinished write left. The
  // lock is held while any copy of the Store lives.
  static Result<Store> Open(const std::filesystem::path& state_dir);

  [[nodiscard]] const std::filesystem::path& dir() const { return dir_; }
  [[nodiscard]] std::filesystem::path CalibrationPath() const { return dir_ / "calibration.json"; }
  // kNotFound when there is none yet.
  [[nodiscard]] Result<calib::CalibrationFile> Current() const;
  [[nodiscard]] Status SaveCalibration(const calib::CalibrationFile& calibration) const;
  // A calibration kept in its session folder (sessions/NAME/calibration.json),
  // with its verifies: the sessions whose verification.json names its
  // `created`.
  struct Kept {
    std::string session;  // "sessions/NAME", relative to the state folder
    nlohmann::json calibration;
    nlohmann::json verification;  // null when never verified
    // Every verification.json naming it, oldest first, each with its
    // "session": the chart's verify and the scene's checks and references.
    std::vector<nlohmann::json> verifications;
  };
  // Every kept calibration, oldest first (the sessions' names are their
  // times). A session whose calibration.json cannot be read is left out,
  // and named in the log.
  [[nodiscard]] std::vector<Kept> KeptCalibrations() const;
  // Every verification.json naming the calibration created at `created`,
  // oldest first, each with its "session", whether or not the calibration
  // is kept in a session.
  [[nodiscard]] std::vector<nlohmann::json> VerificationsOf(const std::string& created) const;
  // The calibration kept in `session` ("sessions/NAME": one of this
  // folder's own, no "..", no other folder), read whole as Current reads
  // the current one; kNotFound when that session keeps none.
  [[nodiscard]] Result<calib::CalibrationFile> KeptCalibration(const std::string& session) const;
  // The highest job number given out or reserved (STATE_DIR/last_job), so
  // that job numbers go on across restarts; 0 when none is stored or it
  // cannot be read. SaveLastJob writes it atomically, with an fsync.
  [[nodiscard]] int LastJob() const;
  [[nodiscard]] Status SaveLastJob(int job) const;
  // Moves a calibration.json that cannot be read aside, to
  // calibration.json.corrupt-<time>, so that the next calibration does not
  // overwrite it; returns where it went.
  [[nodiscard]] Result<std::filesystem::path> SetAsideCalibration() const;
  // The session, with views[k].image written from pngs[k] (a PNG file's
  // bytes, image::EncodePng) and its session.json (and each of `files`, name
  // and contents), in a new folder named by the time; returns the folder. A
  // failure (a full or read-only disk) leaves no part of it behind. `also`
  // writes what else belongs in it (the report) into `partial`, the hidden
  // folder the session is written in, before it is renamed to `folder`: a
  // kill in the middle leaves nothing half-written under the session's name.
  [[nodiscard]] Result<std::filesystem::path> SaveSession(
      const calib::Session& session, const std::vector<std::string>& pngs,
      const std::vector<std::pair<std::string, std::string>>& files = {},
      const std::function<void(const std::filesystem::path& partial,
                               const std::filesystem::path& folder)>& also = {}) const;
  // A PNG written atomically.
  [[nodiscard]] static Status SaveImage(const std::filesystem::path& file, const cv::Mat& image);
  // Where a client's `capture` path points, confined to captures/: relative
  // paths are taken under it, absolute ones must lie in it; "..", symlinks
  // that lead out, NULs and names too long are refused (kInvalidArgument);
  // the folders are created. Empty: a name from the time.
  [[nodiscard]] Result<std::filesystem::path> CapturePath(const std::string& requested) const;

 private:
  class Lock;
  Store(std::filesystem::path dir, std::shared_ptr<const Lock> lock)
      : dir_(std::move(dir)), lock_(std::move(lock)) {}
  // A new, empty session folder named by the time (unique).
  [[nodiscard]] Result<std::filesystem::path> NewSession() const;
  std::filesystem::path dir_;
  std::shared_ptr<const Lock> lock_;
};

}  // namespace pthead::daemon
