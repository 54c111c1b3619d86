// The head as the daemon drives it: the devices, one motion at a time, the
// software limits, a cached position kept fresh by a monitor thread (so that
// `status` never waits on the hardware), and the one safe-state path, Stop.
// A camera that goes away is closed and, by a keeper thread, opened again
// (and streaming) as soon as it is back; meanwhile frames are kDeviceGone.
#pragma once

#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <stop_token>
#include <string>
#include <thread>

#include "pthead/daemon/config.h"
#include "pthead/daemon/devices.h"

namespace pthead::daemon {

// What holds the head (a Lease): one motion, a reset, a capture or a job
// (a calibration, or a verify run).
enum class Activity { kMove, kHome, kCapture, kJob, kVerifyJob };
struct Holder {
  Activity activity = Activity::kMove;
  int job = 0;  // kJob, kVerifyJob: its number
};
// "move", "home", "capture", "job 3": for messages and `busy_with`.
std::string ToString(const Holder& holder);

struct HeadState {
  drivers::Steps steps;
  bool moving = false;
  bool position_known = false;
  std::optional<Holder> busy;  // empty when idle
  std::string fault;           // the unit's last error the monitor saw, empty when fine
  bool unit_gone = false;      // that error said the unit went away
  std::string camera_gone;     // why the camera went away, empty while it is there
};

class Head;

// The right to move the head (and use the camera) until destroyed.
class Lease {
 public:
  Lease(Lease&& other) noexcept : head_(other.head_), stops_seen_(other.stops_seen_) {
    other.head_ = nullptr;
  }
  Lease& operator=(Lease&&) = delete;
  Lease(const Lease&) = delete;
  ~Lease();

 private:
  friend class Head;
  Lease(Head* head, std::uint64_t stops) : head_(head), stops_seen_(stops) {}
  Head* head_;
  // How many stops the head had had when the lease was taken, or last
  // resumed: a stop since then refuses its moves (its holder's thread only).
  mutable std::uint64_t stops_seen_;
};

// Threads (who calls what):
//   main thread:   Start, the destructor.
//   IO thread:     Acquire, OnPosition, and the readers below.
//   any thread:    State, Resolution, StepsFromDegrees, CheckLimits, Limits,
//                  LastMotionEndNs, Stops, DescribeUnit, DescribeCamera:
//                  they never wait for the hardware.
//   worker thread: Move, AwaitStopped, Home, FrameAfter, Lens, Position, each
//                  holding the Lease; they block on the hardware.
//   halter thread: Stop (any thread may; the service uses its halter).
//   its own:       the monitor thread (polls the position, calls the
//                  listener) and the keeper thread (reopens a camera).
class Head {
 public:
  using PositionListener = std::function<void(const HeadState&)>;
  // Starts the camera streaming and the position monitor.
  static Result<std::unique_ptr<Head>> Start(std::unique_ptr<Devices> devices,
                                             const Config& config);
  ~Head();
  Head(const Head&) = delete;
  Head& operator=(const Head&) = delete;

  // kBusy, naming what holds the head, unless it is free.
  Result<Lease> Acquire(Holder what);
  [[nodiscard]] HeadState State() const;
  // `listener` is called when the position or motion changes: on the
  // monitor thread, and on whichever thread (the worker, for a job) runs a
  // Move, Home or Position that sees the change. It must not block.
  void OnPosition(PositionListener listener);

  // Degrees a step on each axis, and whether a target is inside the
  // software and the unit's limits (kLimit naming the axis and the limit
  // otherwise). Any thread; never waits for the hardware.
  [[nodiscard]] drivers::StepSize Resolution() const { return step_; }
  [[nodiscard]] drivers::Steps StepsFromDegrees(double pan_deg, double tilt_deg) const;
  [[nodiscard]] Status CheckLimits(const drivers::Steps& target) const;
  // The limits CheckLimits checks against: the unit's, narrowed by the config's.
  [[nodiscard]] drivers::StepLimits Limits() const;
  // The unit's speed and acceleration, as read at start and after a reset;
  // empty when the unit did not say. Any thread.
  [[nodiscard]] std::optional<drivers::PanTiltSpeeds> Speeds() const;
  // The camera's frame period in seconds, measured from the frames it has
  // delivered (two of one stream, by their sequence numbers); empty before.
  [[nodiscard]] std::optional<double> FramePeriodS() const;
  // How long a fresh frame takes, from asking for one exposed from then on
  // to having it (half a period on average, then the exposure and the
  // delivery), averaged over the last such waits; empty before the first.
  [[nodiscard]] std::optional<double> FrameWaitS() const;

  // These need a Lease and block. A Stop during a move ends it (and the
  // AwaitStopped after a move not waited for) with kCancelled, and one since
  // the lease was taken (or resumed) refuses the move or reset: stopped
  // stays stopped, however the stop and the move cross.
  Result<drivers::Steps> Move(const Lease& lease, const drivers::Steps& target, bool wait);
  Result<drivers::Steps> AwaitStopped(const Lease& lease);
  Result<drivers::Steps> Home(const Lease& lease);
  Result<drivers::Frame> FrameAfter(const Lease& lease, std::int64_t after_ns,
                                    std::chrono::milliseconds timeout);
  Result<drivers::Steps> Position(const Lease& lease);
  // The lens settings the camera reports now (drivers::LensState).
  Result<drivers::LensState> Lens(const Lease& lease);

  // The safe-state path: halts both axes now, from any thread, whoever holds
  // the head. Operations under way end with kCancelled.
  Status Stop();
  // The holder of `lease` has dealt with the stops so far (a failed run,
  // about to return to its start): its moves are allowed again.
  void Resume(const Lease& lease) const { lease.stops_seen_ = stops_.load(); }
  // When the last move ended (the unit reported it done, or the monitor saw
  // it stop), CLOCK_MONOTONIC ns; 0 before any.
  [[nodiscard]] std::int64_t LastMotionEndNs() const { return last_motion_end_ns_.load(); }

  [[nodiscard]] std::string DescribeUnit() const { return unit_description_; }
  [[nodiscard]] std::string DescribeCamera() const;

 private:
  friend class Lease;
  Head(std::unique_ptr<Devices> devices, const Config& config);
  void Release();
  void Monitor(const std::stop_token& stop);
  void Poke();  // wakes the monitor now
  void Publish(const drivers::Steps& steps, bool moving);
  // A motion is over, as `how` says: its end noted, the position read and published.
  Result<drivers::Steps> MotionEnded(const Status& how);
  // Whether a stop came that the lease has not resumed from.
  bool Stopped(const Lease& lease) const;
  // kCancelled, saying where the head stopped, after such a stop.
  Status StoppedDuring(const Lease& lease, const drivers::Steps& at) const;
  // kCancelled after such a stop, before a motion.
  Status NotStopped(const Lease& lease) const;
  // The camera went away (`why`): close it and have the keeper reopen it.
  void CameraGone(const std::string& why);       // needs camera_mu_
  [[nodiscard]] Error CameraIsGone() const;      // kDeviceGone, saying why
  void KeepCamera(const std::stop_token& stop);  // the keeper thread
  void ReadSpeeds();
  void NoteFrame(const drivers::Frame& frame);  // measures the frame period

  // The software limits within the unit's (which a reset may change).
  [[nodiscard]] drivers::StepLimits NarrowLimits(drivers::StepLimits unit) const;

  std::unique_ptr<Devices> devices_;
  drivers::PanTiltUnit& unit_;
  const drivers::StepSize step_;
  const LimitsConfig software_limits_;
  const std::chrono::milliseconds move_timeout_;
  const std::string unit_description_;

  mutable std::mutex mu_;
  std::string camera_description_;  // under mu_: a reopened camera describes itself anew
  drivers::StepLimits limits_;      // under mu_
  std::optional<drivers::PanTiltSpeeds> speeds_;  // under mu_
  std::optional<double> frame_period_s_;          // under mu_
  std::optional<double> frame_wait_s_;            // under mu_
  std::optional<drivers::Frame> last_frame_;      // under mu_: its stamp and sequence only
  HeadState state_;
  PositionListener listener_;
  std::atomic<std::uint64_t> stops_{0};
  std::atomic<bool> motion_{false};  // a move is under way: poll fast
  std::atomic<std::int64_t> last_motion_end_ns_{0};
  drivers::Steps motion_target_;  // under mu_
  int still_ = 0;                 // under mu_: polls without a change during a move

  // The monitor and the keeper end when asked to stop (std::jthread's stop
  // token, which also wakes their waits); ~Head asks, then joins them.
  std::mutex monitor_mu_;
  std::condition_variable_any monitor_cv_;
  bool poke_ = false;  // under monitor_mu_
  std::jthread monitor_;

  // The camera (devices_->camera(), null while gone) is used under camera_mu_.
  std::mutex camera_mu_;
  std::condition_variable_any keeper_cv_;  // the camera went away
  std::jthread keeper_;
};

}  // namespace pthead::daemon
