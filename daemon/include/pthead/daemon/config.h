// The daemon's config file (docs/config.md): devices, chart, paths, logging
// and the simulated head. A bad config stops start-up naming the key.
#pragma once

#include <array>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "pthead/calib/kinematics.h"
#include "pthead/calib/problem.h"
#include "pthead/calib/quality.h"
#include "pthead/calib/solver.h"
#include "pthead/drivers/camera.h"
#include "pthead/drivers/serial_ptu.h"
#include "pthead/result.h"
#include "pthead/sim/config.h"

namespace pthead::daemon {

struct PanTiltConfig {
  std::string driver = "sim";       // "sim" or "serial"
  drivers::SerialPtuConfig serial;  // device, baud, unit_id and timeouts, with their defaults
  int move_timeout_ms = 30000;      // how long a move may take to finish
  // Applied to both axes at start-up when given; else the unit's own.
  std::optional<double> speed_deg_s;
  std::optional<double> accel_deg_s2;
  // The encoders' one-sigma error, in steps: the prior of a scene
  // calibration's per-view angle corrections.
  double encoder_sigma_steps = 1;
  // How far from where it was the head comes back to a pose revisited from
  // the same side, one sigma in steps: the prior of a scene check's per-pose
  // angle errors (verify {"target": "scene"}).
  double repeat_sigma_steps = 0.25;
};

// Software limits inside the unit's own, in degrees: [min, max].
struct LimitsConfig {
  std::optional<std::array<double, 2>> pan_deg;
  std::optional<std::array<double, 2>> tilt_deg;
};

// One motion of a calibration sequence, relative to the view before it.
struct Motion {
  double pan_deg = 0;
  double tilt_deg = 0;
};

struct SequenceConfig {
  std::vector<Motion> motions = {{0, 5}, {5, 0}};  // the paper's: tilt 5, then pan 5 degrees
  int settle_ms = 300;                             // after a move, before the frame
  // "time": wait settle_ms; "vision": grab frames until the chart's corners
  // have moved less than settle_px (their mean shift) between each of three
  // frames in a row, for at most settle_max_ms.
  std::string settle = "time";
  double settle_px = 0.01;
  int settle_max_ms = 2000;
  int frame_timeout_ms = 3000;
  int frames_per_view = 1;  // frames at each still view, their corners averaged
  // Reach every view moving up on both axes, from approach_deg below where
  // an axis would come down, so that backlash is the same at every view.
  // Unset: on for planned views (planned calibrations, verify), off for motions.
  std::optional<bool> approach;
  double approach_deg = 0.5;
  // Where the approach goes below a view: approach_deg, or 0 for straight
  // moves (`approach` unset: on for planned views, off for motion lists).
  [[nodiscard]] double ApproachDegFor(bool planned) const {
    return approach.value_or(planned) ? approach_deg : 0.0;
  }
  calib::Method method = calib::Method::kLm;  // parsed once, at load
  calib::CameraModel model = calib::CameraModel::kPinhole;
};

// How the solver models the head.
struct CalibrationConfig {
  // "ideal": the paper's perpendicular, crossing axes (the solver warns when
  // the views say otherwise); "axes": the tilt axis' skew and offset
  // estimated too (conventions.md, docs/calibration.md).
  calib::KinematicsModel kinematics = calib::KinematicsModel::kIdeal;
  // A scene calibration's start where no chart calibration is current
  // (docs/config.md, `calibration.scene`): the lens' focal length in pixels
  // and the camera's centre in the robot frame, from the drawings. The
  // offset's length is held by the solve.
  std::optional<double> scene_focal_px;
  std::optional<Eigen::Vector3d> scene_offset_m;
};

struct ServerConfig {
  int max_clients = 64;
  int max_clients_per_user = 16;  // root excepted
  int reserved_clients = 8;       // of max_clients, kept from the read-only group
  int line_timeout_ms = 10000;    // to finish a request line once begun
  int max_queued_kib = 8192;      // output waiting for a slow client before it is dropped
  // The socket's group (mode 0660): its members may connect. Empty: the
  // daemon's own group. Under socket activation systemd sets it instead.
  std::string socket_group;
  // Members of this group (other than root and the daemon's own user) may
  // only read: status, calibration.get, job.get, subscribe. Empty: none.
  std::string readonly_group;
};

struct CameraConfig {
  std::string driver = "sim";        // "sim", "v4l2" or "aravis"
  std::string device;                // v4l2: /dev/video0
  std::string device_id;             // aravis: by id
  std::string address;               // aravis: by address
  std::string trigger = "auto";      // aravis: "auto", "software" or "free"
  drivers::CameraSettings settings;  // v4l2 and aravis
};

struct Config {
  std::string socket = "/run/pthead/ptheadd.sock";
  std::string state_dir = "/var/lib/pthead";
  std::string log_level = "info";
  calib::Chart chart;
  PanTiltConfig pan_tilt;
  CameraConfig camera;
  LimitsConfig limits;
  SequenceConfig sequence;
  CalibrationConfig calibration;
  // The verdict's range and thresholds (docs/config.md, `quality`); the
  // pan-tilt range is the unit's, narrowed by `limits`, at start.
  calib::QualityOptions quality;
  ServerConfig server;
  sim::SimConfig sim;
  // When set, the daemon serves the simulated PTU firmware on a pty linked
  // here, for the serial driver to open (pan_tilt.device the same path); a
  // simulated camera then sees that unit.
  std::string sim_serve_ptu;
};

Result<Config> LoadConfig(const std::string& file);

// A motion list: [{"tilt_deg": 5}, {"pan_deg": 5}], each member optional
// (0), each motion within +-90 degrees. `where` names it in errors.
Result<std::vector<Motion>> MotionsFromJson(const nlohmann::json& j, const std::string& where);

}  // namespace pthead::daemon
