// The simulated camera: renders the chart (or, with sim.scene, the head's
// surroundings) from the simulated head's true pose, and streams like a
// V4L2 camera. Frames are exposed at a fixed rate
// into a small queue of buffers; while all buffers are full, new frames are
// dropped, so the queue holds stale frames until they are taken. A frame
// exposed while the head moves or rings is motion-blurred. Frames are
// rendered lazily, when taken, for the interval they were exposed over.
#pragma once

#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>

#include "pthead/drivers/camera.h"
#include "pthead/sim/pan_tilt.h"
#include "pthead/sim/scene.h"
#include "pthead/sim/surroundings.h"

namespace pthead::sim {

struct SimCameraConfig {
  double fps = 30;
  double exposure_ms = 10;
  int buffers = 4;          // as V4L2's queue
  int motion_samples = 6;   // at most this many poses averaged over an exposure during motion
  double time_scale = 1.0;  // as the unit's: frame times shrink with it
  // The lens settings the camera reports (sim.camera.lens: focus, zoom,
  // iris), as a webcam's or a motorised lens's; they do not change the image.
  drivers::LensState lens;
  // sim.scene: textured surroundings seen instead of the chart.
  std::optional<Surroundings> surroundings;
  // Faults.
  int drop_every = 0;           // drop every n-th frame (0: none)
  int stop_after_frames = 0;    // deliver this many frames, then none (0: never stop)
  int unplug_after_frames = 0;  // deliver this many frames, then kDeviceGone (0: never)
  int replug_after_ms = 0;      // after the unplug, plugged back this much later (0: never)
};

// Whether the simulated camera is plugged in. The cameras opened one after
// another on it (the daemon reopens a camera that went away) share it, as
// they would a USB port: the unplug fault strikes once, and a camera opened
// while it is out fails to start until the replug.
class CameraCable {
 public:
  void Unplug(std::int64_t now_ns, int replug_after_ms);
  [[nodiscard]] bool Out(std::int64_t now_ns) const;
  [[nodiscard]] bool Struck() const;  // the unplug fault has struck

 private:
  mutable std::mutex mu_;
  bool struck_ = false;
  std::int64_t back_ns_ = 0;  // plugged back in at; INT64_MAX: never
};

class SimCamera : public drivers::Camera {
 public:
  using Clock = std::function<std::int64_t()>;
  using SleepUntil = std::function<void(std::int64_t ns)>;  // on the clock's time
  // The head is borrowed and must outlive the camera. Tests pass a clock and
  // a sleep that advances it. Without a cable, the camera has its own.
  SimCamera(SimCameraConfig config, Scene scene, RenderOptions render, const SimPanTiltUnit& head,
            Clock clock = drivers::MonotonicNowNs, SleepUntil sleep_until = nullptr,
            std::shared_ptr<CameraCable> cable = nullptr);

  Status Start() override;
  Status Stop() override;
  Result<drivers::Frame> FrameAfter(std::int64_t after_ns,
                                    std::chrono::milliseconds timeout) override;
  // The next queued frame, however stale: what a naive caller gets.
  Result<drivers::Frame> NextQueued(std::chrono::milliseconds timeout);
  Result<drivers::LensState> Lens() override { return config_.lens; }
  [[nodiscard]] std::string Describe() const override { return "simulated camera"; }

 private:
  [[nodiscard]] std::int64_t FrameStartNs(std::uint64_t index) const;
  [[nodiscard]] std::int64_t ExposureNs() const;
  void Capture(std::int64_t now);                       // moves completed exposures into the queue
  Result<drivers::Frame> Develop(std::uint64_t index);  // under mu_
  // The reflectance at time t: the chart, or the surroundings.
  Status RenderAt(std::int64_t t, cv::Mat* out) const;
  // The renders a moving exposure from t0 to t1 is the mean of: enough that
  // the image moves at most kBlurStepPx from one to the next (a blur that
  // fine is lost in the optical blur), from 2 to motion_samples. A ring's
  // last tenths of a pixel need two or three, a move all of them; so that
  // rendering keeps up with the frame rate while the head rings, as a real
  // camera's delivery does.
  [[nodiscard]] int BlurRenders(std::int64_t t0, std::int64_t t1) const;
  static constexpr double kBlurStepPx = 0.1;
  [[nodiscard]] Error Unplugged() const;
  std::uint64_t NoiseSeed(std::uint64_t index, bool still);  // under mu_
  Result<drivers::Frame> Take(std::int64_t after_ns, std::chrono::milliseconds timeout);

  SimCameraConfig config_;
  Scene scene_;
  RenderOptions render_;
  const SimPanTiltUnit& head_;
  Clock clock_;
  SleepUntil sleep_until_;
  std::mutex mu_;
  bool streaming_ = false;
  std::int64_t start_ns_ = 0;
  std::uint64_t next_index_ = 0;      // the next frame to be exposed
  std::deque<std::uint64_t> queued_;  // exposed frames waiting in buffers
  std::uint64_t delivered_ = 0;
  std::shared_ptr<CameraCable> cable_;
  bool unplugged_ = false;  // this camera saw its cable pulled: gone for good
  std::map<std::pair<long, long>, std::uint64_t> still_frames_;  // taken at each pose, still
  RenderBuffers buffers_;
};

}  // namespace pthead::sim
