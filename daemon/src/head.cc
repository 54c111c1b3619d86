#include "pthead/daemon/head.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>

namespace pthead::daemon {

using drivers::Steps;

Lease::~Lease() {
  if (head_ != nullptr) head_->Release();
}

Head::Head(std::unique_ptr<Devices> devices, const Config& config)
    : devices_(std::move(devices)),
      unit_(devices_->pan_tilt()),
      step_(unit_.Resolution()),
      software_limits_(config.limits),
      move_timeout_(config.pan_tilt.move_timeout_ms),
      unit_description_(unit_.Describe()),
      camera_description_(devices_->camera()->Describe()),
      limits_(NarrowLimits(unit_.Limits())) {}

drivers::StepLimits Head::NarrowLimits(drivers::StepLimits l) const {
  auto narrow = [](const std::optional<std::array<double, 2>>& deg, double step, long* lo,
                   long* hi) {
    if (!deg) return;
    *lo = std::max(*lo, static_cast<long>(std::ceil((*deg)[0] / step - 1e-9)));
    *hi = std::min(*hi, static_cast<long>(std::floor((*deg)[1] / step + 1e-9)));
  };
  narrow(software_limits_.pan_deg, step_.pan_deg, &l.pan_min, &l.pan_max);
  narrow(software_limits_.tilt_deg, step_.tilt_deg, &l.tilt_min, &l.tilt_max);
  return l;
}

Steps Head::StepsFromDegrees(double pan_deg, double tilt_deg) const {
  return {drivers::StepsFromDegrees(pan_deg, step_.pan_deg),
          drivers::StepsFromDegrees(tilt_deg, step_.tilt_deg)};
}

Result<std::unique_ptr<Head>> Head::Start(std::unique_ptr<Devices> devices, const Config& config) {
  std::unique_ptr<Head> head(new Head(std::move(devices), config));
  if (Status s = head->devices_->camera()->Start(); !s) return s.error();
  auto at = head->unit_.Position();
  if (!at) return at.error();
  head->Publish(*at, false);
  head->ReadSpeeds();
  head->monitor_ =
      std::jthread([h = head.get()](const std::stop_token& stop) { h->Monitor(stop); });
  head->keeper_ =
      std::jthread([h = head.get()](const std::stop_token& stop) { h->KeepCamera(stop); });
  return head;
}

Head::~Head() {
  for (std::jthread* thread : {&monitor_, &keeper_}) {
    thread->request_stop();
    if (thread->joinable()) thread->join();
  }
  // The head is left at rest: halted, and the unit's word that it stopped.
  const Status halted = unit_.Halt();
  const Status stopped = halted ? unit_.AwaitStopped(std::chrono::seconds(5)) : halted;
  const auto at = stopped ? unit_.Position() : Result<drivers::Steps>(stopped.error());
  if (at) {
    spdlog::info("the motors are halted at pan {} tilt {} steps", at->pan, at->tilt);
  } else {
    spdlog::warn("the motors may not have halted: {}", at.error().message);
  }
  if (drivers::Camera* camera = devices_->camera()) (void)camera->Stop();
}

std::string ToString(const Holder& holder) {
  switch (holder.activity) {
    case Activity::kMove:
      return "move";
    case Activity::kHome:
      return "home";
    case Activity::kCapture:
      return "capture";
    case Activity::kJob:
    case Activity::kVerifyJob:
      return "job " + std::to_string(holder.job);
  }
  return "?";
}

Result<Lease> Head::Acquire(Holder what) {
  std::lock_guard lock(mu_);
  if (state_.busy) {
    return MakeError(ErrorCode::kBusy, "the head is busy with " + ToString(*state_.busy) +
                                           "; wait for it to finish, or stop it");
  }
  state_.busy = what;
  return Lease(this, stops_.load());
}

void Head::Release() {
  std::lock_guard lock(mu_);
  state_.busy.reset();
}

HeadState Head::State() const {
  std::lock_guard lock(mu_);
  return state_;
}

void Head::OnPosition(PositionListener listener) {
  std::lock_guard lock(mu_);
  listener_ = std::move(listener);
}

void Head::Publish(const Steps& steps, bool moving) {
  PositionListener listener;
  HeadState snapshot;
  {
    std::lock_guard lock(mu_);
    const bool changed = !state_.position_known || steps != state_.steps || moving != state_.moving;
    state_.steps = steps;
    state_.moving = moving;
    state_.position_known = true;
    state_.fault.clear();
    state_.unit_gone = false;
    if (!changed) return;
    listener = listener_;
    snapshot = state_;
  }
  if (listener) listener(snapshot);
}

void Head::Monitor(const std::stop_token& stop) {
  std::unique_lock lock(monitor_mu_);
  while (!stop.stop_requested()) {
    // Fast while a move is under way, for smooth position events.
    const auto period = motion_ ? std::chrono::milliseconds(50) : std::chrono::milliseconds(500);
    monitor_cv_.wait_for(lock, stop, period, [&] { return poke_; });
    if (stop.stop_requested()) break;
    poke_ = false;
    lock.unlock();
    auto at = unit_.Position();
    if (at) {
      // A move nobody waits for (move with wait false) ends at its target,
      // or where the position stops changing (halted, stalled).
      if (motion_) {
        std::lock_guard state_lock(mu_);
        still_ = state_.position_known && *at == state_.steps ? still_ + 1 : 0;
        if (*at == motion_target_ || still_ >= 4) {
          motion_ = false;
          last_motion_end_ns_ = drivers::MonotonicNowNs();
        }
      }
      Publish(*at, motion_.load());
    } else {
      std::lock_guard state_lock(mu_);
      state_.fault = at.error().message;
      state_.unit_gone = at.error().code == ErrorCode::kDeviceGone;
    }
    lock.lock();
  }
}

drivers::StepLimits Head::Limits() const {
  std::lock_guard lock(mu_);
  return limits_;
}

Status Head::CheckLimits(const Steps& target) const {
  auto check = [&](const char* axis, long value, long lo, long hi, double step) -> Status {
    if (value >= lo && value <= hi) return {};
    char text[256];
    std::snprintf(text, sizeof text,
                  "%s %ld steps (%.3f deg) is outside the limits %ld..%ld steps (%.3f..%.3f deg)",
                  axis, value, static_cast<double>(value) * step, lo, hi,
                  static_cast<double>(lo) * step, static_cast<double>(hi) * step);
    return MakeError(ErrorCode::kLimit, text);
  };
  const drivers::StepLimits l = Limits();
  if (Status s = check("pan", target.pan, l.pan_min, l.pan_max, step_.pan_deg); !s) return s;
  return check("tilt", target.tilt, l.tilt_min, l.tilt_max, step_.tilt_deg);
}

bool Head::Stopped(const Lease& lease) const { return stops_.load() != lease.stops_seen_; }

Status Head::StoppedDuring(const Lease& lease, const Steps& at) const {
  if (!Stopped(lease)) return {};
  return MakeError(ErrorCode::kCancelled, "stopped by a stop request at pan " +
                                              std::to_string(at.pan) + ", tilt " +
                                              std::to_string(at.tilt) + " steps");
}

Status Head::NotStopped(const Lease& lease) const {
  if (!Stopped(lease)) return {};
  return MakeError(ErrorCode::kCancelled,
                   "stopped by a stop request: the head does not move again until asked anew");
}

Result<Steps> Head::Move(const Lease& lease, const Steps& target, bool wait) {
  if (Status s = CheckLimits(target); !s) return s.error();
  if (Status s = NotStopped(lease); !s) return s.error();
  {
    std::lock_guard lock(mu_);
    motion_target_ = target;
  }
  motion_ = true;
  Poke();
  if (Status s = unit_.MoveTo(target); !s) {
    motion_ = false;
    return s.error();
  }
  // A stop that came while the move was being sent halted the unit before
  // the move began: halt it again, so that stopped means stopped.
  if (Stopped(lease)) (void)unit_.Halt();
  if (!wait) return target;
  return AwaitStopped(lease);
}

Result<Steps> Head::MotionEnded(const Status& how) {
  motion_ = false;
  last_motion_end_ns_ = drivers::MonotonicNowNs();
  if (!how) return how.error();
  auto at = unit_.Position();
  if (!at) return at.error();
  Publish(*at, false);
  return at;
}

Result<Steps> Head::AwaitStopped(const Lease& lease) {
  auto at = MotionEnded(unit_.AwaitStopped(move_timeout_));
  if (!at) return at.error();
  if (Status s = StoppedDuring(lease, *at); !s) return s.error();
  return at;
}

Result<Steps> Head::Home(const Lease& lease) {
  if (Status s = NotStopped(lease); !s) return s.error();
  motion_ = true;
  Poke();
  auto at = MotionEnded(unit_.Home());
  if (!at) return at.error();
  {
    // A reset finds the limits anew.
    const drivers::StepLimits found = NarrowLimits(unit_.Limits());
    std::lock_guard lock(mu_);
    limits_ = found;
  }
  ReadSpeeds();
  if (Status s = StoppedDuring(lease, *at); !s) return s.error();
  return at;
}

void Head::ReadSpeeds() {
  auto speeds = unit_.Speeds();
  if (!speeds) {
    spdlog::warn("the unit's speeds are not known ({}): plans cannot say how long they take",
                 speeds.error().message);
  }
  std::lock_guard lock(mu_);
  speeds_ = speeds ? std::optional(*speeds) : std::nullopt;
}

std::optional<drivers::PanTiltSpeeds> Head::Speeds() const {
  std::lock_guard lock(mu_);
  return speeds_;
}

std::optional<double> Head::FramePeriodS() const {
  std::lock_guard lock(mu_);
  return frame_period_s_;
}

std::optional<double> Head::FrameWaitS() const {
  std::lock_guard lock(mu_);
  return frame_wait_s_;
}

void Head::NoteFrame(const drivers::Frame& frame) {
  std::lock_guard lock(mu_);
  if (last_frame_ && frame.sequence > last_frame_->sequence &&
      frame.exposure_start_ns > last_frame_->exposure_start_ns &&
      frame.exposure_start_ns - last_frame_->exposure_start_ns < 10'000'000'000) {
    frame_period_s_ =
        1e-9 * static_cast<double>(frame.exposure_start_ns - last_frame_->exposure_start_ns) /
        static_cast<double>(frame.sequence - last_frame_->sequence);
  }
  last_frame_ = drivers::Frame{cv::Mat(), frame.exposure_start_ns, frame.sequence};
}

Error Head::CameraIsGone() const {
  std::lock_guard state_lock(mu_);
  return MakeError(ErrorCode::kDeviceGone,
                   "the camera is gone (" + state_.camera_gone +
                       "); pthead opens it again as soon as it is back: check its cable");
}

Result<drivers::LensState> Head::Lens(const Lease& /*lease*/) {
  std::lock_guard lock(camera_mu_);
  drivers::Camera* camera = devices_->camera();
  if (camera == nullptr) return CameraIsGone();
  auto lens = camera->Lens();
  if (!lens && lens.error().code == ErrorCode::kDeviceGone) CameraGone(lens.error().message);
  return lens;
}

Result<drivers::Frame> Head::FrameAfter(const Lease& /*lease*/, std::int64_t after_ns,
                                        std::chrono::milliseconds timeout) {
  std::lock_guard lock(camera_mu_);
  drivers::Camera* camera = devices_->camera();
  if (camera == nullptr) return CameraIsGone();
  const std::int64_t asked_ns = drivers::MonotonicNowNs();
  auto frame = camera->FrameAfter(after_ns, timeout);
  if (!frame && frame.error().code == ErrorCode::kDeviceGone) CameraGone(frame.error().message);
  if (frame) {
    NoteFrame(*frame);
    // A fresh frame's wait (not one exposed before it was asked for).
    if (after_ns >= asked_ns - 1'000'000) {
      const double wait = 1e-9 * static_cast<double>(drivers::MonotonicNowNs() - asked_ns);
      std::lock_guard state_lock(mu_);
      frame_wait_s_ = frame_wait_s_ ? 0.8 * *frame_wait_s_ + 0.2 * wait : wait;
    }
  }
  return frame;
}

void Head::CameraGone(const std::string& why) {
  spdlog::warn("the camera went away: {}", why);
  {
    std::lock_guard state_lock(mu_);
    state_.camera_gone = why;
  }
  keeper_cv_.notify_all();
}

void Head::KeepCamera(const std::stop_token& stop) {
  std::unique_lock lock(camera_mu_);
  for (;;) {
    if (!keeper_cv_.wait(lock, stop, [&] { return !State().camera_gone.empty(); })) return;
    // Closed at once, so that the device is free for its return (a V4L2
    // node held open keeps its number), and outside the lock: closing a
    // camera that went away can take Aravis seconds.
    std::unique_ptr<drivers::Camera> old = devices_->TakeCamera();
    lock.unlock();
    old.reset();
    for (;;) {
      auto camera = devices_->OpenCamera();
      const Status started = camera ? (*camera)->Start() : Status(camera.error());
      if (!started && camera) camera->reset();  // closed outside the lock too
      lock.lock();
      if (stop.stop_requested()) return;
      if (started) {
        const std::string description = (*camera)->Describe();
        devices_->SetCamera(std::move(*camera));
        std::lock_guard state_lock(mu_);
        spdlog::info("the camera is back: {}", description);
        state_.camera_gone.clear();
        camera_description_ = description;
        last_frame_.reset();  // a new stream counts its frames anew
        break;
      }
      if (!started && started.error().code == ErrorCode::kCamera) {
        // Back, but it cannot stream (the USB bus lacks the bandwidth, say):
        // status says why, once; the tries go on, as the cause may pass.
        const std::string why = "it is back but cannot stream: " + started.error().message;
        std::lock_guard state_lock(mu_);
        if (state_.camera_gone != why) spdlog::warn("the camera {}", why);
        state_.camera_gone = why;
      }
      // Not back yet: try again in a second (a failed open is quick).
      keeper_cv_.wait_for(lock, stop, std::chrono::seconds(1), [] { return false; });
      if (stop.stop_requested()) return;
      lock.unlock();
    }
  }
}

std::string Head::DescribeCamera() const {
  std::lock_guard lock(mu_);
  return camera_description_;
}

Result<Steps> Head::Position(const Lease& /*lease*/) {
  auto at = unit_.Position();
  if (at) Publish(*at, motion_.load());
  return at;
}

void Head::Poke() {
  {
    std::lock_guard lock(monitor_mu_);
    poke_ = true;
  }
  monitor_cv_.notify_all();
}

Status Head::Stop() {
  ++stops_;
  const Status halted = unit_.Halt();
  motion_ = false;
  last_motion_end_ns_ = drivers::MonotonicNowNs();
  Poke();
  return halted;
}

}  // namespace pthead::daemon
