// The daemon's config file (docs/config.md): devices, chart, paths, logging
// and the simulated head. A bad config stops start-up naming the key.
#pragma once

#include <optional>
#include <string>

#include "pthead/calib/problem.h"
#include "pthead/drivers/camera.h"
#include "pthead/result.h"
#include "pthead/sim/config.h"

namespace pthead::daemon {

struct PanTiltConfig {
  std::string driver = "sim";  // "sim" or "serial"
  std::string device;          // serial: /dev/ttyUSB0
  int baud = 9600;
  int reply_timeout_ms = 1000;   // serial: how long a reply may take
  int reset_timeout_ms = 60000;  // serial: how long R (reset and home) may take
};

struct CameraConfig {
  std::string driver = "sim";        // "sim", "v4l2" or "aravis"
  std::string device;                // v4l2: /dev/video0
  std::string device_id;             // aravis: by id
  std::string address;               // aravis: by address
  drivers::CameraSettings settings;  // v4l2 and aravis
};

struct Config {
  std::string socket = "/run/pthead/ptheadd.sock";
  std::string state_dir = "/var/lib/pthead";
  std::string log_level = "info";
  calib::Chart chart;
  PanTiltConfig pan_tilt;
  CameraConfig camera;
  sim::SimConfig sim;
  // When set, the daemon serves the simulated PTU firmware on a pty linked
  // here, for the serial driver to open (pan_tilt.device the same path); a
  // simulated camera then sees that unit.
  std::string sim_serve_ptu;
};

Result<Config> LoadConfig(const std::string& file);

}  // namespace pthead::daemon
