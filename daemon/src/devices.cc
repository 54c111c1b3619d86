#include "pthead/daemon/devices.h"

#include <cmath>

#include "pthead/drivers/aravis_camera.h"
#include "pthead/drivers/serial_ptu.h"
#include "pthead/drivers/v4l2_camera.h"
#include "pthead/sim/camera.h"

namespace pthead::daemon {

Result<std::unique_ptr<Devices>> Devices::Open(const Config& config,
                                               std::shared_ptr<drivers::V4l2Io> v4l2) {
  std::unique_ptr<sim::ServedPtu> served_ptu;
  std::unique_ptr<drivers::PanTiltUnit> unit;
  const sim::SimPanTiltUnit* true_head = nullptr;  // what a simulated camera sees
  if (config.pan_tilt.driver == "sim") {
    auto sim_unit = std::make_unique<sim::SimPanTiltUnit>(config.sim.pan_tilt);
    true_head = sim_unit.get();
    unit = std::move(sim_unit);
  } else {
    if (!config.sim_serve_ptu.empty()) {
      sim::FirmwareConfig firmware = config.sim.firmware;
      firmware.unit = config.sim.pan_tilt;
      // "tcp:127.0.0.1:PORT": an Ethernet unit on a loopback port; else a pty.
      const std::string& at = config.sim_serve_ptu;
      auto served = at.rfind("tcp:127.0.0.1:", 0) == 0
                        ? sim::ServedPtu::StartTcp(firmware, std::stoi(at.substr(14)))
                        : sim::ServedPtu::Start(firmware, at);
      if (!served) return served.error().With("sim.serve_ptu");
      served_ptu = std::move(*served);
      true_head = &served_ptu->firmware().unit();
    }
    unit = std::make_unique<drivers::SerialPtu>(config.pan_tilt.serial);
  }
  if (Status s = unit->Open(); !s) return s.error();
  if (config.pan_tilt.speed_deg_s) {  // with accel_deg_s2: the config gives both or neither
    // The same angular speed on both axes, in each axis's own steps.
    auto speed = [&](double step_deg) {
      return drivers::AxisSpeed{
          std::max(1L, std::lround(*config.pan_tilt.speed_deg_s / step_deg)),
          std::max(1L, std::lround(*config.pan_tilt.accel_deg_s2 / step_deg))};
    };
    const drivers::StepSize step = unit->Resolution();
    if (Status s = unit->SetSpeeds(speed(step.pan_deg), speed(step.tilt_deg)); !s) {
      return s.error().With("pan_tilt.speed_deg_s");
    }
  }

  const CameraConfig& cam = config.camera;
  CameraOpener open_camera;
  if (cam.driver == "sim") {
    if (true_head == nullptr) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "a simulated camera needs the simulated head (pan_tilt.driver \"sim\" or "
                       "sim.serve_ptu)");
    }
    // Every camera opened shares the cable that the unplug fault pulls.
    open_camera = [sim = config.sim, true_head, cable = std::make_shared<sim::CameraCable>()]()
        -> Result<std::unique_ptr<drivers::Camera>> {
      return std::unique_ptr<drivers::Camera>(std::make_unique<sim::SimCamera>(
          sim.camera, sim.scene, sim.render, *true_head, drivers::MonotonicNowNs, nullptr, cable));
    };
  } else if (cam.driver == "v4l2") {
    open_camera = [v4l2_config = drivers::V4l2CameraConfig{cam.device, cam.settings},
                   io = std::move(v4l2)]() -> Result<std::unique_ptr<drivers::Camera>> {
      auto camera = drivers::V4l2Camera::Open(v4l2_config, io);
      if (!camera) return camera.error();
      return std::unique_ptr<drivers::Camera>(std::move(*camera));
    };
  } else {
    open_camera = [aravis_config = drivers::AravisCameraConfig{
                       cam.device_id, cam.address, cam.settings,
                       cam.trigger}]() -> Result<std::unique_ptr<drivers::Camera>> {
      auto camera = drivers::AravisCamera::Open(aravis_config);
      if (!camera) return camera.error();
      return std::unique_ptr<drivers::Camera>(std::move(*camera));
    };
  }
  auto d = Of(std::move(unit), std::move(open_camera));
  if (d) (*d)->firmware_ = std::move(served_ptu);
  return d;
}

Result<std::unique_ptr<Devices>> Devices::Of(std::unique_ptr<drivers::PanTiltUnit> unit,
                                             CameraOpener open_camera) {
  std::unique_ptr<Devices> d(new Devices());
  d->pan_tilt_ = std::move(unit);
  d->open_camera_ = std::move(open_camera);
  auto camera = d->open_camera_();
  if (!camera) return camera.error();
  d->camera_ = std::move(*camera);
  return d;
}

}  // namespace pthead::daemon
