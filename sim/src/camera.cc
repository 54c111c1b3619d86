#include "pthead/sim/camera.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>

namespace pthead::sim {

void CameraCable::Unplug(std::int64_t now_ns, int replug_after_ms) {
  std::lock_guard lock(mu_);
  struck_ = true;
  back_ns_ = replug_after_ms > 0 ? now_ns + std::int64_t{replug_after_ms} * 1'000'000
                                 : std::numeric_limits<std::int64_t>::max();
}

bool CameraCable::Out(std::int64_t now_ns) const {
  std::lock_guard lock(mu_);
  return struck_ && now_ns < back_ns_;
}

bool CameraCable::Struck() const {
  std::lock_guard lock(mu_);
  return struck_;
}

SimCamera::SimCamera(SimCameraConfig config, Scene scene, RenderOptions render,
                     const SimPanTiltUnit& head, Clock clock, SleepUntil sleep_until,
                     std::shared_ptr<CameraCable> cable)
    : config_(config),
      scene_(std::move(scene)),
      render_(render),
      head_(head),
      clock_(std::move(clock)),
      sleep_until_(std::move(sleep_until)),
      cable_(cable ? std::move(cable) : std::make_shared<CameraCable>()) {
  if (!sleep_until_) {
    sleep_until_ = [this](std::int64_t t) {
      const std::int64_t now = clock_();
      if (t > now) std::this_thread::sleep_for(std::chrono::nanoseconds(t - now));
    };
  }
}

std::int64_t SimCamera::FrameStartNs(std::uint64_t index) const {
  return start_ns_ + static_cast<std::int64_t>(static_cast<double>(index) * 1e9 /
                                               (config_.fps * config_.time_scale));
}

std::int64_t SimCamera::ExposureNs() const {
  return static_cast<std::int64_t>(config_.exposure_ms * 1e6 / config_.time_scale);
}

Error SimCamera::Unplugged() const {
  return MakeError(ErrorCode::kDeviceGone, "the simulated camera was unplugged after " +
                                               std::to_string(config_.unplug_after_frames) +
                                               " frames");
}

Status SimCamera::Start() {
  std::lock_guard lock(mu_);
  if (unplugged_) return Unplugged();
  if (cable_->Out(clock_())) {
    return MakeError(ErrorCode::kDeviceGone, "the simulated camera is not plugged in");
  }
  if (streaming_) return {};
  streaming_ = true;
  start_ns_ = clock_();
  next_index_ = 0;
  queued_.clear();
  delivered_ = 0;
  return {};
}

Status SimCamera::Stop() {
  std::lock_guard lock(mu_);
  streaming_ = false;
  queued_.clear();
  return {};
}

void SimCamera::Capture(std::int64_t now) {
  for (;;) {
    const std::uint64_t k = next_index_;
    if (FrameStartNs(k) + ExposureNs() > now) return;  // not yet read out
    ++next_index_;
    if (config_.drop_every > 0 && (k + 1) % static_cast<std::uint64_t>(config_.drop_every) == 0) {
      continue;  // fault: the frame is lost
    }
    // No free buffer: the driver drops the new frame, keeping the stale ones.
    if (queued_.size() < static_cast<size_t>(config_.buffers)) queued_.push_back(k);
  }
}

// Fresh sensor noise in every frame. A frame of the head at rest draws it
// from the pose and the number of frames developed there before, not from
// its index in the stream (which depends on timing): the same sequence of
// captures then sees the same images in every run, so that a test against
// the ground truth is repeatable.
std::uint64_t SimCamera::NoiseSeed(std::uint64_t index, bool still) {
  if (!still) return render_.seed + index;
  const drivers::Steps at = head_.StepsAt(FrameStartNs(index));
  const std::uint64_t n = still_frames_[{at.pan, at.tilt}]++;
  // splitmix64's finaliser over the pose and the count.
  std::uint64_t z = render_.seed ^ (static_cast<std::uint64_t>(at.pan) * 0x9e3779b97f4a7c15ULL) ^
                    (static_cast<std::uint64_t>(at.tilt) * 0xc2b2ae3d27d4eb4fULL) ^
                    (n * 0x165667b19e3779f9ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

int SimCamera::BlurRenders(std::int64_t t0, std::int64_t t1) const {
  const int most = std::max(1, config_.motion_samples);
  if (most == 1) return 1;
  // How far the chart's image travels over the exposure, followed at the
  // most renders: the largest move of any of its points from one to the
  // next, summed.
  const std::vector<Eigen::Vector3d> world = scene_.chart.WorldPoints();
  std::vector<Eigen::Vector2d> before, now;
  double path_px = 0;
  for (int i = 0; i < most; ++i) {
    const calib::Rigid T =
        scene_.CameraFromWorld(head_.TrueBaseFromRobot(t0 + (t1 - t0) * i / (most - 1)));
    now.clear();
    for (const Eigen::Vector3d& w : world) now.push_back(calib::Project(scene_.intrinsics, T * w));
    double step = 0;
    for (size_t k = 0; k < before.size(); ++k) step = std::max(step, (now[k] - before[k]).norm());
    path_px += step;
    std::swap(before, now);
  }
  return std::clamp(1 + static_cast<int>(std::ceil(path_px / kBlurStepPx)), 2, most);
}

Status SimCamera::RenderAt(std::int64_t t, cv::Mat* out) const {
  const calib::Rigid camera_from_world = scene_.CameraFromWorld(head_.TrueBaseFromRobot(t));
  if (!config_.surroundings) return RenderReflectance(scene_, camera_from_world, render_, out);
  // What has moved in the surroundings has moved for the simulation's time.
  const double time_s = 1e-9 * static_cast<double>(t) * config_.time_scale;
  return RenderSurroundings(*config_.surroundings, scene_.intrinsics, scene_.image_size,
                            camera_from_world * scene_.base_from_world.Inverse(), time_s, render_,
                            out);
}

Result<drivers::Frame> SimCamera::Develop(std::uint64_t index) {
  const std::int64_t t0 = FrameStartNs(index), t1 = t0 + ExposureNs();
  // Sharp if the head was still through the exposure, else the mean of
  // renders along the way.
  const bool still = head_.SettledAt(t0);
  const int n = still ? 1 : BlurRenders(t0, t1);
  RenderBuffers& b = buffers_;
  for (int i = 0; i < n; ++i) {
    const std::int64_t t = n == 1 ? t0 : t0 + (t1 - t0) * (2 * i + 1) / (2 * n);
    if (auto st = RenderAt(t, &b.reflectance); !st) return st.error();
    if (i == 0) {
      b.reflectance.copyTo(b.sum);
    } else {
      b.sum += b.reflectance;
    }
  }
  if (n > 1) b.sum /= n;
  RenderOptions exposure = render_;
  exposure.seed = NoiseSeed(index, still);
  auto out = Expose(b.sum, exposure, &b);
  if (!out) return out.error();
  return drivers::Frame{*out, t0, index};
}

Result<drivers::Frame> SimCamera::Take(std::int64_t after_ns, std::chrono::milliseconds timeout) {
  const std::int64_t deadline = clock_() + static_cast<std::int64_t>(timeout.count()) * 1'000'000;
  for (;;) {
    std::int64_t wait_until;
    {
      std::lock_guard lock(mu_);
      if (!unplugged_ && streaming_ && cable_->Out(clock_())) unplugged_ = true;
      if (unplugged_) return Unplugged();
      if (!streaming_) {
        return MakeError(ErrorCode::kCamera, "the simulated camera is not streaming");
      }
      const std::int64_t now = clock_();
      Capture(now);
      while (!queued_.empty() && FrameStartNs(queued_.front()) < after_ns) queued_.pop_front();
      const bool stopped = config_.stop_after_frames > 0 &&
                           delivered_ >= static_cast<std::uint64_t>(config_.stop_after_frames);
      if (!queued_.empty() && !stopped) {
        const std::uint64_t k = queued_.front();
        queued_.pop_front();
        ++delivered_;
        if (config_.unplug_after_frames > 0 && !cable_->Struck() &&
            delivered_ >= static_cast<std::uint64_t>(config_.unplug_after_frames)) {
          cable_->Unplug(now, config_.replug_after_ms);
          unplugged_ = true;  // after this frame
        }
        return Develop(k);
      }
      if (now >= deadline) {
        return MakeError(ErrorCode::kTimeout, "the simulated camera delivered no frame within " +
                                                  std::to_string(timeout.count()) + " ms");
      }
      wait_until = std::min(deadline, FrameStartNs(next_index_) + ExposureNs());
    }
    sleep_until_(wait_until);
  }
}

Result<drivers::Frame> SimCamera::FrameAfter(std::int64_t after_ns,
                                             std::chrono::milliseconds timeout) {
  return Take(after_ns, timeout);
}

Result<drivers::Frame> SimCamera::NextQueued(std::chrono::milliseconds timeout) {
  return Take(std::numeric_limits<std::int64_t>::min(), timeout);
}

}  // namespace pthead::sim
