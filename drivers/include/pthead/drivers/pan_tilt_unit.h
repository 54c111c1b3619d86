// PanTiltUnit: the one interface for a pan-tilt head. A real driver (serial
// FLIR/Directed Perception PTU) and the simulated head implement it; nothing
// above drivers/ knows which it has.
//
// Positions are integer steps, as the unit counts them; degrees only at the
// edges (StepsFromDegrees / DegreesFromSteps). Calls block for at most their
// timeout and return an Error with a sentence for the user, never throw.
#pragma once

#include <chrono>
#include <string>

#include "pthead/result.h"

namespace pthead::drivers {

struct Steps {
  long pan = 0;
  long tilt = 0;
  friend bool operator==(const Steps&, const Steps&) = default;
};

struct StepLimits {
  long pan_min = 0, pan_max = 0, tilt_min = 0, tilt_max = 0;
  [[nodiscard]] bool Contains(const Steps& s) const {
    return s.pan >= pan_min && s.pan <= pan_max && s.tilt >= tilt_min && s.tilt <= tilt_max;
  }
};

// The angle of one step on each axis. Real units differ per axis (a
// PTU-D46-17 pans at 185.1428 and tilts at 46.2857 arc-seconds a step).
struct StepSize {
  double pan_deg = 0.0072;
  double tilt_deg = 0.0072;
  friend bool operator==(const StepSize&, const StepSize&) = default;
};

// An axis's cruise speed and its acceleration (and deceleration).
struct AxisSpeed {
  long steps_per_s = 0;
  long steps_per_s2 = 0;
};
struct PanTiltSpeeds {
  AxisSpeed pan, tilt;
};

// Threads: every method may be called from any thread, at once: the head's
// worker, monitor and halter threads share a unit. A driver serialises its
// commands itself; Halt never waits for them.
class PanTiltUnit {
 public:
  PanTiltUnit() = default;
  virtual ~PanTiltUnit() = default;
  PanTiltUnit(const PanTiltUnit&) = delete;
  PanTiltUnit& operator=(const PanTiltUnit&) = delete;

  // Opens the device and brings it to a known state (for the PTU: echo off,
  // terse feedback, immediate execution), reading its resolution and limits.
  virtual Status Open() = 0;
  // The steps the unit has reached (not those it was asked for).
  virtual Result<Steps> Position() = 0;
  // Starts a move to absolute steps; kLimit if outside the unit's limits.
  virtual Status MoveTo(const Steps& target) = 0;
  // Waits until both axes have stopped; kTimeout after `timeout`. Axes that
  // stop short of the target without a Halt are an error naming both
  // positions (a stall, a unit that did not execute the move).
  virtual Status AwaitStopped(std::chrono::milliseconds timeout) = 0;
  // Stops both axes at once. The safe-state path: it must work whatever
  // else is going on, from any thread, and never wait for another call to
  // finish (it may return before the unit has confirmed the halt).
  virtual Status Halt() = 0;
  // Speed and acceleration for the moves that follow.
  virtual Status SetSpeeds(const AxisSpeed& pan, const AxisSpeed& tilt) = 0;
  // The speed and acceleration moves use now, as the unit reports them.
  virtual Result<PanTiltSpeeds> Speeds() = 0;
  // Homes the unit (a reset for the PTU); slow. Clears a fault that needs
  // a reset, and reads the limits again.
  virtual Status Home() = 0;
  // Degrees a step on each axis, as read from the unit.
  [[nodiscard]] virtual StepSize Resolution() const = 0;
  [[nodiscard]] virtual StepLimits Limits() const = 0;
  // For logs and status: "serial /dev/ttyUSB0 (PTU-D46 v3.0)", "sim".
  [[nodiscard]] virtual std::string Describe() const = 0;
};

// Whole steps nearest an angle: 5 degrees at 0.0072 is 694 steps (4.9968).
long StepsFromDegrees(double degrees, double step_deg);
double DegreesFromSteps(long steps, double step_deg);

}  // namespace pthead::drivers
