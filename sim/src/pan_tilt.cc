#include "pthead/sim/pan_tilt.h"

#include <cmath>

namespace pthead::sim {

using calib::DegToRad;
using calib::Rigid;

namespace {
constexpr size_t kHistory = 64;  // moves kept for the camera's look-back

double Sign(double x) { return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0); }
}  // namespace

SimPanTiltUnit::SimPanTiltUnit(SimPanTiltConfig config, Clock clock)
    : config_(std::move(config)), clock_(std::move(clock)) {
  history_.push_back(Segment{clock_(), AxisMove(0, 0, config_.pan), AxisMove(0, 0, config_.tilt)});
}

double SimPanTiltUnit::Seconds(std::int64_t from_ns, std::int64_t to_ns) const {
  return static_cast<double>(to_ns - from_ns) * 1e-9 * config_.time_scale;
}

std::int64_t SimPanTiltUnit::EndNs(const Segment& s) const {
  const double d = std::max(s.pan.Duration(), s.tilt.Duration());
  return s.start_ns + static_cast<std::int64_t>(d / config_.time_scale * 1e9);
}

const SimPanTiltUnit::Segment& SimPanTiltUnit::SegmentAt(std::int64_t t_ns) const {
  for (auto it = history_.rbegin(); it != history_.rend(); ++it) {
    if (it->start_ns <= t_ns) return *it;
  }
  return history_.front();
}

Status SimPanTiltUnit::Open() {
  std::lock_guard lock(mu_);
  open_ = true;
  return {};
}

Result<drivers::Steps> SimPanTiltUnit::Position() { return StepsAt(clock_()); }

drivers::Steps SimPanTiltUnit::StepsAt(std::int64_t t_ns) const {
  std::lock_guard lock(mu_);
  const Segment& s = SegmentAt(t_ns);
  const double t = Seconds(s.start_ns, t_ns);
  return {std::lround(s.pan.PositionAt(t)), std::lround(s.tilt.PositionAt(t))};
}

void SimPanTiltUnit::StartSegment(std::int64_t now, double pan_to, double tilt_to) {
  const Segment& last = history_.back();
  const double pan_from = std::round(last.pan.PositionAt(Seconds(last.start_ns, now)));
  const double tilt_from = std::round(last.tilt.PositionAt(Seconds(last.start_ns, now)));
  Segment s{now, AxisMove(pan_from, pan_to, config_.pan),
            AxisMove(tilt_from, tilt_to, config_.tilt), last.pan_backlash, last.tilt_backlash};
  // Backlash: on a reversal, the true angle lags the counted steps by it.
  if (const double d = Sign(pan_to - pan_from); d != 0) {
    s.pan_backlash = d * 0.5 * config_.backlash_steps;
  }
  if (const double d = Sign(tilt_to - tilt_from); d != 0) {
    s.tilt_backlash = d * 0.5 * config_.backlash_steps;
  }
  history_.push_back(s);
  while (history_.size() > kHistory) history_.pop_front();
  changed_.notify_all();
}

Status SimPanTiltUnit::MoveTo(const drivers::Steps& target) {
  if (!config_.limits.Contains(target)) {
    const auto& l = config_.limits;
    const bool pan_out = target.pan < l.pan_min || target.pan > l.pan_max;
    const long value = pan_out ? target.pan : target.tilt;
    const long lo = pan_out ? l.pan_min : l.tilt_min, hi = pan_out ? l.pan_max : l.tilt_max;
    return MakeError(ErrorCode::kLimit, std::string(pan_out ? "pan" : "tilt") + " " +
                                            std::to_string(value) +
                                            " steps is outside the unit's limits " +
                                            std::to_string(lo) + " to " + std::to_string(hi));
  }
  std::lock_guard lock(mu_);
  if (!open_) return MakeError(ErrorCode::kDeviceGone, "the simulated unit is not open");
  const std::int64_t now = clock_();
  double pan = static_cast<double>(target.pan), tilt = static_cast<double>(target.tilt);
  if (config_.stall_fraction > 0) {  // fault: the motor stalls short of its target
    const Segment& last = history_.back();
    const double p0 = last.pan.PositionAt(Seconds(last.start_ns, now));
    const double t0 = last.tilt.PositionAt(Seconds(last.start_ns, now));
    pan = std::round(p0 + config_.stall_fraction * (pan - p0));
    tilt = std::round(t0 + config_.stall_fraction * (tilt - t0));
  }
  StartSegment(now, pan, tilt);
  requested_ = target;
  return {};
}

Status SimPanTiltUnit::AwaitStopped(std::chrono::milliseconds timeout) {
  std::unique_lock lock(mu_);
  const std::int64_t deadline = clock_() + static_cast<std::int64_t>(timeout.count()) * 1'000'000;
  for (;;) {
    const std::int64_t now = clock_();
    const std::int64_t end = EndNs(history_.back());
    if (now >= end) {
      const Segment& s = history_.back();
      const drivers::Steps at{std::lround(s.pan.to()), std::lround(s.tilt.to())};
      if (at == requested_) return {};
      return MakeError(ErrorCode::kMotorFault,
                       "the simulated unit stopped short of its target (a stall): at pan " +
                           std::to_string(at.pan) + ", tilt " + std::to_string(at.tilt) +
                           " steps, asked for pan " + std::to_string(requested_.pan) + ", tilt " +
                           std::to_string(requested_.tilt));
    }
    if (now >= deadline) {
      return MakeError(ErrorCode::kTimeout, "the simulated unit was still moving after " +
                                                std::to_string(timeout.count()) + " ms");
    }
    // Sleep on the real clock; a halt or a new move wakes the wait.
    const std::int64_t wake = std::min(end, deadline);
    changed_.wait_for(lock, std::chrono::nanoseconds(std::max<std::int64_t>(wake - now, 0)));
  }
}

Status SimPanTiltUnit::Halt() {
  std::lock_guard lock(mu_);
  const std::int64_t now = clock_();
  const Segment& s = history_.back();
  const double t = Seconds(s.start_ns, now);
  // Decelerate from where the axes are, then rest on the nearest whole step.
  const Segment halt{now, s.pan.HaltedAt(t), s.tilt.HaltedAt(t), s.pan_backlash, s.tilt_backlash};
  const double pan = std::round(halt.pan.to()), tilt = std::round(halt.tilt.to());
  const Segment rest{EndNs(halt), AxisMove(pan, pan, config_.pan),
                     AxisMove(tilt, tilt, config_.tilt), s.pan_backlash, s.tilt_backlash};
  history_.push_back(halt);
  history_.push_back(rest);
  requested_ = {std::lround(pan), std::lround(tilt)};
  while (history_.size() > kHistory) history_.pop_front();
  changed_.notify_all();
  return {};
}

Status SimPanTiltUnit::Home() {
  {
    std::lock_guard lock(mu_);
    if (!open_) return MakeError(ErrorCode::kDeviceGone, "the simulated unit is not open");
    StartSegment(clock_(), 0, 0);
    requested_ = {0, 0};
  }
  return AwaitStopped(std::chrono::milliseconds(60'000));
}

std::int64_t SimPanTiltUnit::MoveEndNs() const {
  std::lock_guard lock(mu_);
  return EndNs(history_.back());
}

drivers::Steps SimPanTiltUnit::Target() const {
  std::lock_guard lock(mu_);
  const Segment& s = history_.back();
  return {std::lround(s.pan.to()), std::lround(s.tilt.to())};
}

Status SimPanTiltUnit::SetSpeeds(const drivers::AxisSpeed& pan, const drivers::AxisSpeed& tilt) {
  for (const drivers::AxisSpeed& a : {pan, tilt}) {
    if (a.steps_per_s <= 0 || a.steps_per_s2 <= 0) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "the simulated unit needs a positive speed and acceleration");
    }
  }
  SetProfiles({static_cast<double>(pan.steps_per_s), static_cast<double>(pan.steps_per_s2)},
              {static_cast<double>(tilt.steps_per_s), static_cast<double>(tilt.steps_per_s2)});
  return {};
}

Result<drivers::PanTiltSpeeds> SimPanTiltUnit::Speeds() {
  std::lock_guard lock(mu_);
  auto axis = [](const AxisProfile& p) {
    return drivers::AxisSpeed{std::lround(p.speed_steps_s), std::lround(p.accel_steps_s2)};
  };
  return drivers::PanTiltSpeeds{axis(config_.pan), axis(config_.tilt)};
}

void SimPanTiltUnit::SetProfiles(const AxisProfile& pan, const AxisProfile& tilt) {
  std::lock_guard lock(mu_);
  config_.pan = pan;
  config_.tilt = tilt;
}

AxisProfile SimPanTiltUnit::PanProfile() const {
  std::lock_guard lock(mu_);
  return config_.pan;
}

AxisProfile SimPanTiltUnit::TiltProfile() const {
  std::lock_guard lock(mu_);
  return config_.tilt;
}

bool SimPanTiltUnit::SettledAt(std::int64_t t_ns) const {
  std::lock_guard lock(mu_);
  const Segment& s = SegmentAt(t_ns);
  const bool moved = s.pan.Duration() > 0 || s.tilt.Duration() > 0;
  const std::int64_t settled =
      EndNs(s) +
      (moved ? static_cast<std::int64_t>(config_.settle_ms / config_.time_scale * 1e6) : 0);
  return t_ns >= settled;
}

Rigid SimPanTiltUnit::TrueBaseFromRobot(std::int64_t t_ns) const {
  std::lock_guard lock(mu_);
  const Segment& s = SegmentAt(t_ns);
  const double t = Seconds(s.start_ns, t_ns);
  double pan_deg = (s.pan.PositionAt(t) - s.pan_backlash) * config_.step.pan_deg;
  double tilt_deg = (s.tilt.PositionAt(t) - s.tilt_backlash) * config_.step.tilt_deg;
  // After a move the head rings, decaying to 5% within settle_ms.
  const double since = t - std::max(s.pan.Duration(), s.tilt.Duration());
  if (since > 0 && (s.pan.Duration() > 0 || s.tilt.Duration() > 0) && config_.settle_ms > 0) {
    const double tau = config_.settle_ms * 1e-3 / 3.0;
    const double ring = config_.settle_amplitude_deg * std::exp(-since / tau) *
                        std::sin(2 * calib::kPi * config_.settle_frequency_hz * since);
    if (s.pan.Duration() > 0) pan_deg += ring;
    if (s.tilt.Duration() > 0) tilt_deg += ring;
  }
  return sim::TrueBaseFromRobot(config_, pan_deg, tilt_deg);
}

Rigid TrueBaseFromRobot(const SimPanTiltConfig& c, double pan_deg, double tilt_deg) {
  const Eigen::Vector3d axis =
      calib::RotationZ(DegToRad(c.axis_skew_deg)) * Eigen::Vector3d::UnitX();
  const Rigid tilt{Eigen::AngleAxisd(DegToRad(tilt_deg), axis).toRotationMatrix(),
                   Eigen::Vector3d::Zero()};
  const Rigid offset{Eigen::Matrix3d::Identity(), c.tilt_axis_offset_m};
  const Rigid pan{calib::RotationY(DegToRad(pan_deg)), Eigen::Vector3d::Zero()};
  return pan * offset * tilt * offset.Inverse();
}

ModelAxes ModelAxesOf(const SimPanTiltConfig& c) {
  // offset = [x, y, z] = beta * a + alpha * y_axis + z * z_axis with a the
  // tilt axis [cos s, sin s, 0]: the part along a is no motion at all, and
  // the part along the pan axis commutes with the pan.
  const double s = DegToRad(c.axis_skew_deg);
  const Eigen::Vector3d& d = c.tilt_axis_offset_m;
  const double alpha = d.y() - d.x() * std::tan(s);
  return {{calib::KinematicsModel::kAxes, s, d.z()}, Eigen::Vector3d(0, alpha, 0)};
}

}  // namespace pthead::sim
