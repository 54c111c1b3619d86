// Camera: the one interface for a streaming camera (V4L2, Aravis, or the
// simulated head's). Frames carry the time their exposure started, so that
// a caller can ask for one exposed after the head settled.
#pragma once

#include <chrono>
#include <cstdint>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "pthead/result.h"

namespace pthead::drivers {

struct Frame {
  cv::Mat image;                       // CV_8UC1 or CV_16UC1 grey
  std::int64_t exposure_start_ns = 0;  // CLOCK_MONOTONIC
  std::uint64_t sequence = 0;  // the device's frame count since Start(), dropped frames included
};

// What a real driver negotiates with its device; unset members keep the
// device's own setting.
struct CameraSettings {
  int width = 0;  // 0 with height 0: the device's current size
  int height = 0;
  double fps = 0;            // 0: the device's current rate
  std::string pixel_format;  // empty: the best the device offers
  std::optional<double> exposure_us;
  bool exposure_auto = false;  // leave the device's automatic exposure on (else it is turned off)
  std::optional<double> gain;
  // A lens the device focuses itself (a webcam's): autofocus is turned off
  // and this focus set (V4L2 FOCUS_ABSOLUTE); unset, the focus it has is kept.
  std::optional<int> focus;
  int buffers = 4;  // streaming buffers (V4L2) or the Aravis buffer pool
  // A size negotiated above this many pixels is refused: every frame, and
  // what detection takes, grows with it.
  std::int64_t max_pixels = 40'000'000;
  // How much later than the driver's reckoning a frame may be stamped;
  // unset: 100 ms for uvcvideo (UVC stamps are 35 to 150 ms late), else 0.
  std::optional<double> latency_ms;
};

// One lens setting a device reports: what it is ("focus", "zoom" or
// "iris"), the device's control that holds it (V4L2 "FOCUS_ABSOLUTE", a
// GenICam feature's name), and its value in that control's units.
struct LensSetting {
  std::string what;
  std::string control;
  double value = 0;
};
// Every lens setting a device reports (none for a fixed lens, or a device
// that reports none): recorded with a calibration (calibration.json
// camera.lens) and compared with it by verify and point.
using LensState = std::vector<LensSetting>;

// Why a negotiated size is refused (more than settings.max_pixels), or empty.
inline std::string TooManyPixels(int width, int height, const CameraSettings& settings) {
  if (static_cast<std::int64_t>(width) * height <= settings.max_pixels) return "";
  return "delivers " + std::to_string(width) + "x" + std::to_string(height) +
         " pixels, more than camera.max_pixels (" + std::to_string(settings.max_pixels) +
         "); ask for a smaller size (camera.width, camera.height) or raise the limit";
}

// Threads: Start, Stop, FrameAfter and Lens are called one at a time (the
// head holds its camera lock around them), from the head's worker or keeper
// thread; Describe from any thread. A driver's own threads (Aravis's
// free-running drain) stay inside it.
class Camera {
 public:
  Camera() = default;
  virtual ~Camera() = default;
  Camera(const Camera&) = delete;
  Camera& operator=(const Camera&) = delete;

  virtual Status Start() = 0;
  virtual Status Stop() = 0;
  // The first frame whose exposure started at or after `after_ns`
  // (CLOCK_MONOTONIC), dropping older queued frames; kTimeout if none
  // arrives within `timeout`.
  virtual Result<Frame> FrameAfter(std::int64_t after_ns, std::chrono::milliseconds timeout) = 0;
  // The lens settings the device reports now (LensState). Called as
  // FrameAfter is.
  virtual Result<LensState> Lens() = 0;
  [[nodiscard]] virtual std::string Describe() const = 0;
};

// CLOCK_MONOTONIC now, in nanoseconds: the clock of Frame timestamps.
std::int64_t MonotonicNowNs();

}  // namespace pthead::drivers
