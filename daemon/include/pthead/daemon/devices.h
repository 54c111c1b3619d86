// The head's two devices, chosen independently by the config: the pan-tilt
// unit (simulated, or the serial PTU) and the camera (simulated, V4L2 or
// Aravis). The simulated camera renders from the simulated unit's true pose,
// so it needs that unit: the in-process one, or the simulated firmware the
// daemon serves on a pty for the serial driver (sim.serve_ptu).
//
// A camera that went away is closed (TakeCamera) and opened again as the
// config says (OpenCamera) once it is back; the serial unit reopens itself.
#pragma once

#include <functional>
#include <memory>

#include "pthead/daemon/config.h"
#include "pthead/drivers/camera.h"
#include "pthead/drivers/pan_tilt_unit.h"
#include "pthead/drivers/v4l2_camera.h"
#include "pthead/sim/pan_tilt.h"
#include "pthead/sim/ptu_firmware.h"

namespace pthead::daemon {

// Threads: Open and Of on main at start-up; pan_tilt() for the head's
// threads (the unit is safe to share: see PanTiltUnit); camera(),
// TakeCamera and SetCamera under the head's camera lock; OpenCamera on the
// head's keeper thread.
class Devices {
 public:
  // Opens both devices (the unit: Open(); the camera: negotiated, not yet
  // streaming). Errors name the device and what to check. Tests pass a fake
  // V4L2 device behind `v4l2`.
  static Result<std::unique_ptr<Devices>> Open(
      const Config& config, std::shared_ptr<drivers::V4l2Io> v4l2 = drivers::SystemV4l2Io());
  using CameraOpener = std::function<Result<std::unique_ptr<drivers::Camera>>()>;
  // A unit already open, and how to open the camera: what Open ends with,
  // and how tests put devices of their own under the head.
  static Result<std::unique_ptr<Devices>> Of(std::unique_ptr<drivers::PanTiltUnit> unit,
                                             CameraOpener open_camera);

  drivers::PanTiltUnit& pan_tilt() { return *pan_tilt_; }
  // The camera, or null after TakeCamera until SetCamera.
  drivers::Camera* camera() { return camera_.get(); }
  // Gives up the camera, to be closed outside the caller's locks (closing a
  // camera that went away can take Aravis seconds).
  std::unique_ptr<drivers::Camera> TakeCamera() { return std::move(camera_); }
  void SetCamera(std::unique_ptr<drivers::Camera> camera) { camera_ = std::move(camera); }
  // A new camera as the config says, not yet streaming. Any thread.
  [[nodiscard]] Result<std::unique_ptr<drivers::Camera>> OpenCamera() const {
    return open_camera_();
  }

 private:
  Devices() = default;
  // Destroyed bottom up: the camera borrows the simulated unit.
  std::unique_ptr<sim::ServedPtu> firmware_;
  std::unique_ptr<drivers::PanTiltUnit> pan_tilt_;
  CameraOpener open_camera_;
  std::unique_ptr<drivers::Camera> camera_;
};

}  // namespace pthead::daemon
