// The head's two devices, chosen independently by the config: the pan-tilt
// unit (simulated, or the serial PTU) and the camera (simulated, V4L2 or
// Aravis). The simulated camera renders from the simulated unit's true pose,
// so it needs that unit: the in-process one, or the simulated firmware the
// daemon serves on a pty for the serial driver (sim.serve_ptu).
#pragma once

#include <memory>

#include "pthead/daemon/config.h"
#include "pthead/drivers/camera.h"
#include "pthead/drivers/pan_tilt_unit.h"
#include "pthead/sim/pan_tilt.h"
#include "pthead/sim/ptu_firmware.h"

namespace pthead::daemon {

class Devices {
 public:
  // Opens both devices (the unit: Open(); the camera: negotiated, not yet
  // streaming). Errors name the device and what to check.
  static Result<std::unique_ptr<Devices>> Open(const Config& config);

  drivers::PanTiltUnit& pan_tilt() { return *pan_tilt_; }
  drivers::Camera& camera() { return *camera_; }

 private:
  Devices() = default;
  // Destroyed bottom up: the camera borrows the simulated unit.
  std::unique_ptr<sim::SimPanTiltUnit> sim_unit_;
  std::unique_ptr<sim::PtyPtu> firmware_;
  std::unique_ptr<drivers::PanTiltUnit> pan_tilt_;
  std::unique_ptr<drivers::Camera> camera_;
};

}  // namespace pthead::daemon
