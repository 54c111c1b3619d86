#include "pthead/sim/motion.h"

#include <algorithm>
#include <cmath>

namespace pthead::sim {

AxisMove::AxisMove(double from, double to, const AxisProfile& profile)
    : from_(from), to_(to), direction_(to >= from ? 1.0 : -1.0), accel_(profile.accel_steps_s2) {
  const double d = std::abs(to - from);
  const double v = profile.speed_steps_s, a = profile.accel_steps_s2;
  if (d == 0) return;
  if (d < v * v / a) {  // triangular: never reaches cruise speed
    t_accel_ = std::sqrt(d / a);
    peak_speed_ = a * t_accel_;
    t_cruise_ = 0;
  } else {
    t_accel_ = v / a;
    peak_speed_ = v;
    t_cruise_ = (d - v * v / a) / v;
  }
  duration_s_ = 2 * t_accel_ + t_cruise_;
}

double AxisMove::PositionAt(double t) const {
  if (t <= 0) return from_;
  if (t >= duration_s_) return to_;
  double s;
  if (initial_speed_ > 0) {  // a halt: decelerate from initial speed
    s = initial_speed_ * t - 0.5 * accel_ * t * t;
  } else if (t < t_accel_) {
    s = 0.5 * accel_ * t * t;
  } else if (t < t_accel_ + t_cruise_) {
    s = 0.5 * accel_ * t_accel_ * t_accel_ + peak_speed_ * (t - t_accel_);
  } else {
    const double td = duration_s_ - t;
    s = std::abs(to_ - from_) - 0.5 * accel_ * td * td;
  }
  return from_ + direction_ * s;
}

AxisMove AxisMove::HaltedAt(double t) const {
  AxisMove halt;
  const double here = PositionAt(t);
  halt.from_ = here;
  halt.direction_ = direction_;
  halt.accel_ = accel_;
  if (t <= 0 || t >= duration_s_) {
    halt.to_ = here;
    return halt;
  }
  double speed;
  if (t < t_accel_) {
    speed = accel_ * t;
  } else if (t < t_accel_ + t_cruise_) {
    speed = peak_speed_;
  } else {
    speed = accel_ * (duration_s_ - t);
  }
  halt.initial_speed_ = speed;
  halt.duration_s_ = speed / accel_;
  halt.to_ = here + direction_ * speed * speed / (2 * accel_);
  return halt;
}

}  // namespace pthead::sim
