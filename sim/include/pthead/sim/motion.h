// Trapezoidal motion of one stepper axis: accelerate, cruise, decelerate.
#pragma once

namespace pthead::sim {

struct AxisProfile {
  double speed_steps_s = 2000;   // cruise speed
  double accel_steps_s2 = 8000;  // acceleration and deceleration
};

// A move of one axis from `from` to `to` steps under a profile.
class AxisMove {
 public:
  AxisMove() = default;
  AxisMove(double from, double to, const AxisProfile& profile);
  // Seconds from start to stop.
  [[nodiscard]] double Duration() const { return duration_s_; }
  // Position (steps, fractional) `t` seconds after the start.
  [[nodiscard]] double PositionAt(double t) const;
  // Where a halt at `t` brings the axis (decelerating at the profile's rate),
  // and the move that does it.
  [[nodiscard]] AxisMove HaltedAt(double t) const;
  [[nodiscard]] double from() const { return from_; }
  [[nodiscard]] double to() const { return to_; }

 private:
  double from_ = 0, to_ = 0;
  double direction_ = 1;
  double accel_ = 1, peak_speed_ = 0;
  double t_accel_ = 0, t_cruise_ = 0, duration_s_ = 0;
  double initial_speed_ = 0;  // for halts: the move starts already moving
};

}  // namespace pthead::sim
