// The simulated pan-tilt unit: integer steps, trapezoidal motion in real
// time (scaled by time_scale for fast tests), limits, homing, halt, a
// damped vibration after each move, and optional imperfections and faults.
//
// It keeps its recent motion, so that the simulated camera can ask where the
// head truly was at any moment of an exposure (TrueBaseFromRobot).
#pragma once

#include <Eigen/Core>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>

#include "pthead/calib/kinematics.h"
#include "pthead/drivers/camera.h"
#include "pthead/drivers/pan_tilt_unit.h"
#include "pthead/sim/motion.h"

namespace pthead::sim {

struct SimPanTiltConfig {
  drivers::StepSize step;       // degrees a step on each axis (0.0072 both by default)
  AxisProfile pan{2000, 8000};  // steps/s, steps/s^2
  AxisProfile tilt{2000, 8000};
  drivers::StepLimits limits{-25000, 25000, -6250, 4166};  // +-180, -45..+30 degrees
  double settle_ms = 150;              // the vibration after a move decays within this
  double settle_amplitude_deg = 0.02;  // its amplitude when the move ends
  double settle_frequency_hz = 12;
  double time_scale = 1.0;  // 10: moves take a tenth of the time
  // Imperfections (off by default: the ideal kinematics of conventions.md).
  double backlash_steps = 0;                                     // lost on each reversal
  Eigen::Vector3d tilt_axis_offset_m = Eigen::Vector3d::Zero();  // tilt axis off the pan axis
  double axis_skew_deg = 0;  // tilt axis turned about z away from x
  // Faults.
  double stall_fraction = 0;  // 0.9: every move stops at 90% of its way
};

// The simulated unit's true base_from_robot at these angles (no vibration):
//   Ry(pan) * T(offset) * R(a, tilt) * T(-offset),  a = Rz(axis_skew) * x
// with the whole 3-vector tilt_axis_offset_m.
calib::Rigid TrueBaseFromRobot(const SimPanTiltConfig& config, double pan_deg, double tilt_deg);

// The simulated axes as conventions.md's `axes` model has them. The model
// keeps only the offset's component along the axes' common perpendicular
// (z): the rest (along the tilt axis, or the pan axis) changes no image and
// moves the origin of the base and robot frames along the pan axis by
// `shift`:
//   TrueBaseFromRobot(config, pan, tilt)
//       = T(shift) * calib::BaseFromRobot({pan, tilt}, kinematics) * T(-shift)
// so the model's camera_from_robot is the sim's times T(shift), and its
// base_from_world T(-shift) times the sim's.
struct ModelAxes {
  calib::Kinematics kinematics;  // model kAxes
  Eigen::Vector3d shift = Eigen::Vector3d::Zero();
};
ModelAxes ModelAxesOf(const SimPanTiltConfig& config);

class SimPanTiltUnit : public drivers::PanTiltUnit {
 public:
  using Clock = std::function<std::int64_t()>;  // CLOCK_MONOTONIC ns
  explicit SimPanTiltUnit(SimPanTiltConfig config, Clock clock = drivers::MonotonicNowNs);

  Status Open() override;
  Result<drivers::Steps> Position() override;
  Status MoveTo(const drivers::Steps& target) override;
  Status AwaitStopped(std::chrono::milliseconds timeout) override;
  Status Halt() override;
  Status Home() override;
  Status SetSpeeds(const drivers::AxisSpeed& pan, const drivers::AxisSpeed& tilt) override;
  Result<drivers::PanTiltSpeeds> Speeds() override;
  [[nodiscard]] drivers::StepSize Resolution() const override { return config_.step; }
  [[nodiscard]] drivers::StepLimits Limits() const override { return config_.limits; }
  [[nodiscard]] std::string Describe() const override { return "simulated pan-tilt unit"; }

  // Ground truth at a CLOCK_MONOTONIC time not older than the last few
  // moves: the true base_from_robot (with vibration and imperfections).
  [[nodiscard]] calib::Rigid TrueBaseFromRobot(std::int64_t t_ns) const;
  // The steps the unit would report at that time.
  [[nodiscard]] drivers::Steps StepsAt(std::int64_t t_ns) const;
  // Whether the axes move (or still ring after a move) at that time.
  [[nodiscard]] bool SettledAt(std::int64_t t_ns) const;
  // When the current move ends (CLOCK_MONOTONIC ns).
  [[nodiscard]] std::int64_t MoveEndNs() const;
  // Where the current move ends, in steps.
  [[nodiscard]] drivers::Steps Target() const;
  // New speed and acceleration for moves from now on.
  void SetProfiles(const AxisProfile& pan, const AxisProfile& tilt);
  [[nodiscard]] AxisProfile PanProfile() const;
  [[nodiscard]] AxisProfile TiltProfile() const;
  [[nodiscard]] std::int64_t Now() const { return clock_(); }

 private:
  struct Segment {
    std::int64_t start_ns = 0;
    AxisMove pan, tilt;
    double pan_backlash = 0, tilt_backlash = 0;  // steps the true angle lags
  };
  [[nodiscard]] double Seconds(std::int64_t from_ns, std::int64_t to_ns) const;
  [[nodiscard]] const Segment& SegmentAt(std::int64_t t_ns) const;
  [[nodiscard]] std::int64_t EndNs(const Segment& s) const;
  void StartSegment(std::int64_t now, double pan_to, double tilt_to);

  SimPanTiltConfig config_;
  Clock clock_;
  mutable std::mutex mu_;
  std::condition_variable changed_;
  std::deque<Segment> history_;  // the last moves, oldest first
  drivers::Steps requested_;     // where the last move was asked to go (a halt: where it rests)
  bool open_ = false;
};

}  // namespace pthead::sim
