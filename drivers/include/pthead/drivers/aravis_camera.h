// A GenICam camera (GigE Vision or USB3 Vision) through Aravis 0.8,
// delivered as 8- or 16-bit grey (Mono8, Mono16, Mono12, Mono12p as 16-bit,
// Bayer 8-bit as its grey).
//
// Triggers left on by another program are cleared at open. With a software
// trigger (camera.trigger "software", the default where the camera has one)
// each frame is exposed on the driver's command, after the settle: a USB3
// Vision stream that held a frame back while its buffers were full can then
// not pass it off as fresh. Free running, a thread drains the stream as
// frames arrive and keeps only the newest, so the pool is never full (a
// USB3 Vision stream with no free buffer stops its transfers and delivers
// held frames later, freshly stamped); frames are then taken by their stamp.
//
// By address, the camera is opened directly (GVCP to that address only, no
// discovery). By device id, Aravis looks the camera up, which for GigE Vision
// means a discovery broadcast on every interface.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>

#include "pthead/drivers/camera.h"

namespace pthead::drivers {

struct AravisCameraConfig {
  std::string device_id;  // "Vendor-Model-Serial", as arv-tool lists it
  std::string address;    // or a GigE Vision camera's IPv4 address
  // pixel_format: "Mono8", "Mono16", "Mono12", "Mono12p" or a Bayer 8-bit
  // format; empty keeps the camera's if pthead reads it, else Mono8.
  CameraSettings settings;
  // "auto": software where the camera has it, else free running;
  // "software" (an error where the camera has none); "free".
  std::string trigger = "auto";
};

// A GenICam image (`format` a PFNC pixel format) as 8- or 16-bit grey, each
// line `x_padding` bytes longer than its pixels; kCamera for a format pthead
// does not read or a buffer too short.
Result<cv::Mat> GreyFromGenicam(std::uint32_t format, const void* data, std::size_t size, int width,
                                int height, int x_padding);

class AravisCamera : public Camera {
 public:
  static Result<std::unique_ptr<AravisCamera>> Open(AravisCameraConfig config);
  ~AravisCamera() override;

  Status Start() override;
  Status Stop() override;
  // With a software trigger: returns what is queued to the pool, waits for
  // `after_ns`, triggers, and takes the first frame that arrives after the
  // trigger, exposed no earlier than it. Free running: waits for the newest
  // frame the drain kept to be fresh enough; its exposure start is the
  // host's arrival time less the exposure time, one frame period and
  // camera.latency_ms, so a frame is never taken as fresher than it is.
  // On a timeout the camera is probed: one that no longer answers is
  // kDeviceGone; the message counts the stream's failures and underruns.
  Result<Frame> FrameAfter(std::int64_t after_ns, std::chrono::milliseconds timeout) override;
  // A motorised lens's FocusStepper, FocalLengthStepper and ApertureStepper
  // (the names Basler's optic control gives them), where the camera has them.
  Result<LensState> Lens() override;
  [[nodiscard]] std::string Describe() const override;

  [[nodiscard]] int Width() const { return width_; }
  [[nodiscard]] int Height() const { return height_; }
  [[nodiscard]] double Fps() const { return fps_; }
  [[nodiscard]] double ExposureUs() const { return exposure_us_; }  // as last read back
  [[nodiscard]] bool Mono16() const { return mono16_; }
  [[nodiscard]] bool SoftwareTrigger() const { return software_trigger_; }

 private:
  struct Handles;  // the GObjects, kept out of this header
  explicit AravisCamera(AravisCameraConfig config);
  // The config's pixel format, region, controls and trigger, in that order
  // (each step its own function).
  Status Configure();
  Status ConfigureFormat();  // model_, pixel_format_, mono16_
  // Binning, decimation, ReverseX/Y and chunk mode another program left
  // set: back to the plain image, recorded in leftovers_.
  Status ResetLeftovers();
  Status ConfigureRegion();      // width_, height_
  Status ConfigureControls();    // exposure and focus auto off, frame rate, exposure, gain
  Status ReadExposureAndRate();  // fps_, exposure_us_ as the camera has them now
  Status ConfigureTrigger();
  // FrameAfter's steps, under mu_.
  [[nodiscard]] Error Gone() const;  // the camera stopped answering
  bool StillAnswers();               // a GVCP read; false (and lost_) where it fails
  // Returns what the stream holds to the pool, waits for `after_ns` (within
  // `deadline_ns`) and triggers: *triggered_ns is when.
  Status Trigger(std::int64_t after_ns, std::int64_t deadline_ns, std::chrono::milliseconds timeout,
                 std::int64_t* triggered_ns);
  [[nodiscard]] std::string Statistics() const;
  [[nodiscard]] std::string Name() const;
  void Drain();  // the free-running drain thread

  AravisCameraConfig config_;
  std::unique_ptr<Handles> h_;
  std::mutex mu_;
  std::atomic<bool> lost_{false};
  std::string model_;
  int width_ = 0, height_ = 0;
  // Read back at each frame (under mu_), read by the accessors from any thread.
  std::atomic<double> fps_{0}, exposure_us_{0};
  std::string leftovers_;  // what ResetLeftovers set back, for Describe
  bool mono16_ = false;
  std::uint32_t pixel_format_ = 0;
  bool software_trigger_ = false;
  bool streaming_ = false;

  // Free running: the drain thread and the one buffer it holds back
  // (Handles::kept).
  std::thread drain_;
  std::mutex kept_mu_;
  std::condition_variable kept_cv_;
  bool draining_ = false;  // under kept_mu_
};

}  // namespace pthead::drivers
