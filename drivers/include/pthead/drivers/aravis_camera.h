// A GenICam camera (GigE Vision or USB3 Vision) through Aravis 0.8,
// delivered as 8- or 16-bit grey (Mono8, Mono16).
//
// By address, the camera is opened directly (GVCP to that address only, no
// discovery). By device id, Aravis looks the camera up, which for GigE Vision
// means a discovery broadcast on every interface.
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>

#include "pthead/drivers/camera.h"

namespace pthead::drivers {

struct AravisCameraConfig {
  std::string device_id;  // "Vendor-Model-Serial", as arv-tool lists it
  std::string address;    // or a GigE Vision camera's IPv4 address
  // pixel_format: "Mono8" or "Mono16"; empty keeps Mono8/Mono16 if set, else Mono8.
  CameraSettings settings;
};

class AravisCamera : public Camera {
 public:
  static Result<std::unique_ptr<AravisCamera>> Open(AravisCameraConfig config);
  ~AravisCamera() override;

  Status Start() override;
  Status Stop() override;
  // Pops filled buffers, returning stale ones to the pool. The exposure
  // start is the host's arrival time less the exposure time and one frame
  // period, so a frame is never taken as fresher than it is. On a timeout
  // the camera is probed: one that no longer answers is kDeviceGone.
  Result<Frame> FrameAfter(std::int64_t after_ns, std::chrono::milliseconds timeout) override;
  [[nodiscard]] std::string Describe() const override;

  [[nodiscard]] int Width() const { return width_; }
  [[nodiscard]] int Height() const { return height_; }
  [[nodiscard]] double Fps() const { return fps_; }
  [[nodiscard]] double ExposureUs() const { return exposure_us_; }
  [[nodiscard]] bool Mono16() const { return mono16_; }

 private:
  struct Handles;  // the GObjects, kept out of this header
  explicit AravisCamera(AravisCameraConfig config);
  Status Configure();
  [[nodiscard]] std::string Name() const;

  AravisCameraConfig config_;
  std::unique_ptr<Handles> h_;
  std::mutex mu_;
  std::atomic<bool> lost_{false};
  std::string model_;
  int width_ = 0, height_ = 0;
  double fps_ = 0, exposure_us_ = 0;
  bool mono16_ = false;
  bool streaming_ = false;
};

}  // namespace pthead::drivers
