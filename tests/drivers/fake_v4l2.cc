#include "drivers/fake_v4l2.h"

#include <fcntl.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <opencv2/imgcodecs.hpp>
#include <thread>

namespace pthead::test {

FakeV4l2::FakeV4l2(FakeV4l2Config config)
    : config_(std::move(config)),
      fourcc_(config_.formats.at(0)),
      width_(config_.sizes.at(0).first),
      height_(config_.sizes.at(0).second),
      fps_den_(static_cast<std::uint32_t>(std::lround(config_.fps))) {
  controls_[V4L2_CID_EXPOSURE_AUTO] = V4L2_EXPOSURE_APERTURE_PRIORITY;
  controls_[V4L2_CID_EXPOSURE_ABSOLUTE] = 100;
  controls_[V4L2_CID_EXPOSURE] = 100;
  controls_[V4L2_CID_GAIN] = 0;
  if (config_.has_lens_controls) {
    controls_[V4L2_CID_FOCUS_AUTO] = 1;
    controls_[V4L2_CID_FOCUS_ABSOLUTE] = kFocusDefault;
    controls_[V4L2_CID_ZOOM_ABSOLUTE] = config_.zoom_left;
    controls_[V4L2_CID_PAN_ABSOLUTE] = config_.digital_pan_left;
    controls_[V4L2_CID_TILT_ABSOLUTE] = 0;
    controls_[V4L2_CID_AUTO_WHITE_BALANCE] = 1;
  }
}

bool FakeV4l2::LensControl(std::uint32_t id) const {
  return config_.has_lens_controls &&
         (id == V4L2_CID_FOCUS_AUTO || id == V4L2_CID_FOCUS_ABSOLUTE ||
          id == V4L2_CID_ZOOM_ABSOLUTE || id == V4L2_CID_PAN_ABSOLUTE ||
          id == V4L2_CID_TILT_ABSOLUTE || id == V4L2_CID_AUTO_WHITE_BALANCE);
}

v4l2_queryctrl FakeV4l2::LensRange(std::uint32_t id) {
  v4l2_queryctrl q{};
  q.id = id;
  q.step = 1;
  switch (id) {
    case V4L2_CID_FOCUS_AUTO:
    case V4L2_CID_AUTO_WHITE_BALANCE:
      q.type = V4L2_CTRL_TYPE_BOOLEAN;
      q.maximum = 1;
      q.default_value = 1;
      break;
    case V4L2_CID_FOCUS_ABSOLUTE:
      q.maximum = 255;
      q.default_value = kFocusDefault;
      break;
    case V4L2_CID_ZOOM_ABSOLUTE:
      q.minimum = 100;
      q.maximum = 400;
      q.default_value = 100;
      break;
    default:  // PAN_ABSOLUTE, TILT_ABSOLUTE: arc-seconds, as in the UVC mapping
      q.minimum = -36000;
      q.maximum = 36000;
      q.step = 3600;
      break;
  }
  return q;
}

double FakeV4l2::Scale() const {
  if (!config_.has_lens_controls) return 1;
  // A focus step moves the image's scale by 0.1%, a zoom of 2 doubles it.
  return (1 + 0.001 * (controls_.at(V4L2_CID_FOCUS_ABSOLUTE) - kFocusDefault)) *
         controls_.at(V4L2_CID_ZOOM_ABSOLUTE) / 100.0;
}

FakeV4l2::~FakeV4l2() = default;

int FakeV4l2::Fail(int err) {
  errno = err;
  return -1;
}

std::uint8_t FakeV4l2::Pattern(std::uint32_t sequence, int x, int y) {
  // Smooth enough to survive JPEG, and different from one frame to the next.
  return static_cast<std::uint8_t>(40u + static_cast<std::uint32_t>((x / 8 + y / 8) % 2) * 120u +
                                   (sequence % 8u) * 8u);
}

int FakeV4l2::OpenFds() const {
  std::lock_guard lock(mu_);
  return static_cast<int>(fds_.size());
}

int FakeV4l2::Mapped() const {
  std::lock_guard lock(mu_);
  return static_cast<int>(mapped_.size());
}

std::int32_t FakeV4l2::Control(std::uint32_t id) const {
  std::lock_guard lock(mu_);
  return controls_.at(id);
}

std::int64_t FakeV4l2::ExposureStartNs(std::uint32_t sequence) const {
  std::lock_guard lock(mu_);
  const auto period = static_cast<std::int64_t>(1e9 * fps_num_ / fps_den_);
  return stream_start_ns_ + static_cast<std::int64_t>(sequence) * period;
}

std::uint32_t FakeV4l2::FramesExposed() const {
  std::lock_guard lock(mu_);
  return next_frame_;
}

bool FakeV4l2::ExposureControl(std::uint32_t id) const {
  if (!config_.has_exposure) return false;
  if (id == V4L2_CID_EXPOSURE_AUTO) return true;
  return id == (config_.exposure_absolute ? V4L2_CID_EXPOSURE_ABSOLUTE : V4L2_CID_EXPOSURE);
}

bool FakeV4l2::Unplugged() const {
  return unplugged_ || (config_.frames_then_unplug >= 0 &&
                        next_frame_ >= static_cast<std::uint32_t>(config_.frames_then_unplug));
}

bool FakeV4l2::Dead(int fd) const { return Unplugged() || fds_.at(fd).generation != generation_; }

void FakeV4l2::Unplug() {
  std::lock_guard lock(mu_);
  unplugged_ = true;
}

void FakeV4l2::LimitBandwidthToMjpeg(bool limited) {
  std::lock_guard lock(mu_);
  config_.bandwidth_for_mjpeg_only = limited;
}

void FakeV4l2::Replug() {
  std::lock_guard lock(mu_);
  unplugged_ = false;
  config_.frames_then_unplug = -1;
  ++generation_;
  streaming_ = false;
  owner_ = -1;
  bufs_.clear();
  next_frame_ = 0;
}

std::size_t FakeV4l2::FrameBytes() const {
  const int bpp = fourcc_ == V4L2_PIX_FMT_GREY ? 1 : 2;  // YUYV, UYVY, Y10, Y12, Y16: 2
  return static_cast<std::size_t>((width_ * bpp + config_.stride_pad) * height_);
}

int FakeV4l2::Open(const char* /*path*/, int flags) {
  std::lock_guard lock(mu_);
  if (config_.open_errno != 0) return Fail(config_.open_errno);
  // Out, or back under another number while the old device is held open.
  const bool held = std::any_of(fds_.begin(), fds_.end(),
                                [&](const auto& f) { return f.second.generation != generation_; });
  if (Unplugged() || held) return Fail(ENOENT);
  const int fd = next_fd_++;
  fds_[fd] = {flags, generation_};
  return fd;
}

int FakeV4l2::Close(int fd) {
  std::lock_guard lock(mu_);
  if (fds_.erase(fd) == 0) return Fail(EBADF);
  if (owner_ == fd) {  // closing frees the buffers, as the kernel does
    streaming_ = false;
    owner_ = -1;
    bufs_.clear();
  }
  return 0;
}

std::int64_t FakeV4l2::FrameReadyNs(std::uint32_t k) const {
  const auto period = static_cast<std::int64_t>(1e9 * fps_num_ / fps_den_);
  return stream_start_ns_ + (static_cast<std::int64_t>(k) + 1) * period +
         std::int64_t{config_.uvc_first_packet_ms} * 1'000'000;
}

void FakeV4l2::Fill(Buf& b, std::uint32_t k) {
  const auto period = static_cast<std::int64_t>(1e9 * fps_num_ / fps_den_);
  const std::int64_t start = stream_start_ns_ + static_cast<std::int64_t>(k) * period;
  const bool uvc = config_.uvc_first_packet_ms > 0;
  // uvcvideo flags every buffer start-of-exposure but stamps it with the
  // host's time when the first packet comes (uvc_video_decode_start).
  const bool soe = config_.start_of_exposure_stamps || uvc;
  std::int64_t stamp = config_.start_of_exposure_stamps && !uvc ? start : FrameReadyNs(k);
  if (config_.realtime_stamps) {
    timespec mono{}, real{};
    ::clock_gettime(CLOCK_MONOTONIC, &mono);
    ::clock_gettime(CLOCK_REALTIME, &real);
    stamp += (real.tv_sec - mono.tv_sec) * 1'000'000'000 + (real.tv_nsec - mono.tv_nsec);
  }
  b.info.timestamp.tv_sec = stamp / 1'000'000'000;
  b.info.timestamp.tv_usec = (stamp % 1'000'000'000) / 1000;
  // uvc_queue.c says MONOTONIC whatever clock uvcvideo was loaded with.
  b.info.flags = (b.info.flags & ~std::uint32_t{V4L2_BUF_FLAG_TSTAMP_SRC_MASK} &
                  ~std::uint32_t{V4L2_BUF_FLAG_QUEUED}) |
                 V4L2_BUF_FLAG_DONE | V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC |
                 (soe ? V4L2_BUF_FLAG_TSTAMP_SRC_SOE : V4L2_BUF_FLAG_TSTAMP_SRC_EOF);
  b.info.sequence = k;
  const int bpp = fourcc_ == V4L2_PIX_FMT_GREY ? 1 : 2;
  const int stride = width_ * bpp + config_.stride_pad;
  if (config_.has_lens_controls && controls_[V4L2_CID_FOCUS_AUTO] != 0) {
    // Continuous autofocus hunts: the focus, and so the scale, moves on.
    static constexpr int kHunt[] = {0, 4, 8, 4, 0, -4, -8, -4};
    controls_[V4L2_CID_FOCUS_ABSOLUTE] = kFocusDefault + kHunt[k % 8];
  }
  const double scale = Scale();
  // The pattern as the lens images it: scaled about the image's centre.
  auto pattern = [&](int x, int y) {
    if (scale == 1) return Pattern(k, x, y);
    const double cx = width_ / 2.0, cy = height_ / 2.0;
    return Pattern(k, static_cast<int>(std::lround((x - cx) / scale + cx)),
                   static_cast<int>(std::lround((y - cy) / scale + cy)));
  };
  if (fourcc_ == V4L2_PIX_FMT_MJPEG) {
    cv::Mat grey(height_, width_, CV_8UC1);
    for (int y = 0; y < height_; ++y)
      for (int x = 0; x < width_; ++x) grey.at<std::uint8_t>(y, x) = pattern(x, y);
    std::vector<std::uint8_t> jpeg;
    cv::imencode(".jpg", grey, jpeg, {cv::IMWRITE_JPEG_QUALITY, 95});
    if (config_.corrupt_jpeg_every > 0 &&
        (k + 1) % static_cast<std::uint32_t>(config_.corrupt_jpeg_every) == 0) {
      jpeg.erase(jpeg.begin(), jpeg.begin() + 64);  // its first packet lost on the bus
    }
    if (config_.truncate_jpeg_every > 0 &&
        (k + 1) % static_cast<std::uint32_t>(config_.truncate_jpeg_every) == 0) {
      jpeg.resize(jpeg.size() * 2 / 3);  // its last packets lost: no EOI
    }
    if (config_.jpeg_claims_side > 0) {  // a hostile device: the frame header lies
      for (size_t i = 0; i + 8 < jpeg.size(); ++i) {
        if (jpeg[i] == 0xff && jpeg[i + 1] == 0xc0) {  // SOF0: length, precision, height, width
          for (size_t at : {i + 5, i + 7}) {
            jpeg[at] = static_cast<std::uint8_t>(config_.jpeg_claims_side >> 8);
            jpeg[at + 1] = static_cast<std::uint8_t>(config_.jpeg_claims_side & 0xff);
          }
          break;
        }
      }
    }
    std::copy(jpeg.begin(), jpeg.end(), b.memory.begin());
    b.info.bytesused = static_cast<std::uint32_t>(jpeg.size());
  } else {
    for (int y = 0; y < height_; ++y) {
      std::uint8_t* row = b.memory.data() + static_cast<std::ptrdiff_t>(y) * stride;
      for (int x = 0; x < width_; ++x) {
        const std::uint8_t v = pattern(x, y);
        if (fourcc_ == V4L2_PIX_FMT_GREY) {
          row[x] = v;
        } else if (fourcc_ == V4L2_PIX_FMT_Y16 || fourcc_ == V4L2_PIX_FMT_Y10 ||
                   fourcc_ == V4L2_PIX_FMT_Y12) {
          // Little-endian words; Y10 and Y12 use their low 10 or 12 bits.
          const int shift = fourcc_ == V4L2_PIX_FMT_Y10 ? 6 : fourcc_ == V4L2_PIX_FMT_Y12 ? 4 : 0;
          const auto w = static_cast<std::uint16_t>((v * 257) >> shift);
          std::memcpy(row + 2 * x, &w, 2);
        } else if (fourcc_ == V4L2_PIX_FMT_UYVY) {  // chroma, then luma
          row[2 * x] = 128;
          row[2 * x + 1] = v;
        } else {  // YUYV: luma, then alternating chroma
          row[2 * x] = v;
          row[2 * x + 1] = 128;
        }
      }
    }
    b.info.bytesused = static_cast<std::uint32_t>(stride * height_);
  }
  b.queued = false;
  b.done = true;
}

void FakeV4l2::Advance(std::int64_t now) {
  if (!streaming_) return;
  while (FrameReadyNs(next_frame_) <= now && !Unplugged()) {
    if (config_.frames_then_silence >= 0 &&
        next_frame_ >= static_cast<std::uint32_t>(config_.frames_then_silence)) {
      return;
    }
    auto free = std::find_if(bufs_.begin(), bufs_.end(), [](const Buf& b) { return b.queued; });
    // With every buffer full the frame is dropped; the full ones go stale.
    if (free != bufs_.end()) {
      // The queue is first in, first out.
      auto oldest = std::min_element(bufs_.begin(), bufs_.end(), [](const Buf& a, const Buf& b) {
        if (a.queued != b.queued) return a.queued;
        return a.info.reserved < b.info.reserved;
      });
      Fill(*oldest, next_frame_);
    }
    ++next_frame_;
  }
}

int FakeV4l2::Ioctl(int fd, unsigned long request, void* arg) {
  std::lock_guard lock(mu_);
  if (fds_.count(fd) == 0) return Fail(EBADF);
  Advance(drivers::MonotonicNowNs());
  if (Dead(fd) && request != VIDIOC_STREAMOFF && request != VIDIOC_REQBUFS) return Fail(ENODEV);
  const bool other_owner = owner_ >= 0 && owner_ != fd;
  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* cap = static_cast<v4l2_capability*>(arg);
      *cap = {};
      std::snprintf(reinterpret_cast<char*>(cap->driver), sizeof cap->driver, "%s",
                    config_.uvc_first_packet_ms > 0 ? "uvcvideo" : "fake");
      std::snprintf(reinterpret_cast<char*>(cap->card), sizeof cap->card, "Fake Camera");
      const std::uint32_t capture =
          config_.multi_planar ? V4L2_CAP_VIDEO_CAPTURE_MPLANE : V4L2_CAP_VIDEO_CAPTURE;
      cap->device_caps = (config_.capture ? capture : V4L2_CAP_VIDEO_OUTPUT) | V4L2_CAP_STREAMING;
      cap->capabilities = cap->device_caps | V4L2_CAP_DEVICE_CAPS;
      return 0;
    }
    case VIDIOC_ENUM_FMT: {
      auto* d = static_cast<v4l2_fmtdesc*>(arg);
      if (d->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || d->index >= config_.formats.size()) {
        return Fail(EINVAL);
      }
      d->pixelformat = config_.formats[d->index];
      return 0;
    }
    case VIDIOC_G_FMT:
    case VIDIOC_S_FMT: {
      auto* f = static_cast<v4l2_format*>(arg);
      if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      if (request == VIDIOC_S_FMT) {
        if (other_owner || !bufs_.empty()) return Fail(EBUSY);
        const std::uint32_t want = f->fmt.pix.pixelformat;
        if (std::find(config_.formats.begin(), config_.formats.end(), want) !=
            config_.formats.end()) {
          fourcc_ = want;  // else the current one stays, as drivers do
        }
        auto nearest = std::min_element(
            config_.sizes.begin(), config_.sizes.end(), [&](const auto& a, const auto& b) {
              auto d = [&](const std::pair<int, int>& s) {
                return std::abs(s.first - static_cast<int>(f->fmt.pix.width)) +
                       std::abs(s.second - static_cast<int>(f->fmt.pix.height));
              };
              return d(a) < d(b);
            });
        width_ = nearest->first;
        height_ = nearest->second;
      }
      const int bpp = fourcc_ == V4L2_PIX_FMT_GREY ? 1 : 2;
      f->fmt.pix.pixelformat = fourcc_;
      f->fmt.pix.width = static_cast<std::uint32_t>(width_);
      f->fmt.pix.height = static_cast<std::uint32_t>(height_);
      f->fmt.pix.field = V4L2_FIELD_NONE;
      f->fmt.pix.bytesperline = fourcc_ == V4L2_PIX_FMT_MJPEG
                                    ? 0
                                    : static_cast<std::uint32_t>(width_ * bpp + config_.stride_pad);
      f->fmt.pix.sizeimage = static_cast<std::uint32_t>(FrameBytes());
      return 0;
    }
    case VIDIOC_G_PARM:
    case VIDIOC_S_PARM: {
      auto* p = static_cast<v4l2_streamparm*>(arg);
      if (p->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      if (request == VIDIOC_S_PARM) {
        if (streaming_) return Fail(EBUSY);
        const v4l2_fract t = p->parm.capture.timeperframe;
        if (t.numerator == 0 || t.denominator == 0) return Fail(EINVAL);
        // Rates from 1 to 200 fps, in whole frames per second.
        const double fps = std::clamp(static_cast<double>(t.denominator) / t.numerator, 1.0, 200.0);
        fps_num_ = 1;
        fps_den_ = static_cast<std::uint32_t>(std::lround(fps));
      }
      p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
      p->parm.capture.timeperframe = {fps_num_, fps_den_};
      return 0;
    }
    case VIDIOC_QUERYCTRL: {
      auto* q = static_cast<v4l2_queryctrl*>(arg);
      const std::uint32_t id = q->id;
      *q = {};
      q->id = id;
      if (ExposureControl(id)) {
        q->minimum = id == V4L2_CID_EXPOSURE_AUTO ? 0 : 1;
        q->maximum = id == V4L2_CID_EXPOSURE_AUTO ? 3 : 5000;
        q->step = id == V4L2_CID_EXPOSURE_AUTO ? 1 : config_.exposure_step;
        return 0;
      }
      if (id == V4L2_CID_GAIN && config_.has_gain) {
        q->minimum = 0;
        q->maximum = 255;
        return 0;
      }
      if (LensControl(id)) {
        *q = LensRange(id);
        return 0;
      }
      return Fail(EINVAL);
    }
    case VIDIOC_S_CTRL:
    case VIDIOC_G_CTRL: {
      auto* c = static_cast<v4l2_control*>(arg);
      const bool known = ExposureControl(c->id) || (c->id == V4L2_CID_GAIN && config_.has_gain);
      if (LensControl(c->id)) {
        if (request == VIDIOC_G_CTRL) {
          c->value = controls_[c->id];
          return 0;
        }
        const v4l2_queryctrl range = LensRange(c->id);
        if (c->value < range.minimum || c->value > range.maximum) return Fail(ERANGE);
        // uvcvideo refuses a manual focus while autofocus is on (EACCES, as
        // the control is then inactive).
        if (c->id == V4L2_CID_FOCUS_ABSOLUTE && controls_[V4L2_CID_FOCUS_AUTO] != 0) {
          return Fail(EACCES);
        }
        controls_[c->id] = c->value;
        return 0;
      }
      if (!known) return Fail(EINVAL);
      if (request == VIDIOC_G_CTRL) {
        c->value = controls_[c->id];
      } else {
        if (c->value < 0 || c->value > (c->id == V4L2_CID_GAIN ? 255 : 5000)) return Fail(ERANGE);
        // The control framework rounds to the control's step (v4l2-ctrls-core.c).
        const int step =
            c->id == V4L2_CID_EXPOSURE_AUTO || c->id == V4L2_CID_GAIN ? 1 : config_.exposure_step;
        controls_[c->id] = (c->value + step / 2) / step * step;
      }
      return 0;
    }
    case VIDIOC_REQBUFS: {
      auto* r = static_cast<v4l2_requestbuffers*>(arg);
      if (r->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || r->memory != V4L2_MEMORY_MMAP)
        return Fail(EINVAL);
      if (other_owner || streaming_) return Fail(EBUSY);
      if (!mapped_.empty() && r->count > 0) return Fail(EBUSY);
      bufs_.clear();
      if (r->count == 0) {
        owner_ = -1;
        return 0;
      }
      r->count = std::clamp<std::uint32_t>(r->count, 2, 8);
      bufs_.resize(r->count);
      for (std::uint32_t i = 0; i < r->count; ++i) {
        Buf& b = bufs_[i];
        b.memory.assign(FrameBytes(), 0);
        b.info = {};
        b.info.index = i;
        b.info.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
        b.info.memory = V4L2_MEMORY_MMAP;
        b.info.length = static_cast<std::uint32_t>(FrameBytes());
        b.info.m.offset = i * 4096;
      }
      owner_ = fd;
      return 0;
    }
    case VIDIOC_QUERYBUF:
    case VIDIOC_QBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (other_owner || b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->index >= bufs_.size()) {
        return Fail(EINVAL);
      }
      Buf& buf = bufs_[b->index];
      if (request == VIDIOC_QBUF) {
        if (buf.queued || buf.done) return Fail(EINVAL);
        buf.queued = true;
        buf.info.reserved = ++queue_order_;  // filled first in, first out
        buf.info.flags = V4L2_BUF_FLAG_QUEUED;
      }
      *b = buf.info;
      return 0;
    }
    case VIDIOC_DQBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (other_owner || !streaming_) return Fail(EINVAL);
      auto done = bufs_.end();
      for (auto it = bufs_.begin(); it != bufs_.end(); ++it) {
        if (it->done && (done == bufs_.end() || it->info.sequence < done->info.sequence)) done = it;
      }
      if (done == bufs_.end()) {
        if ((fds_[fd].flags & O_NONBLOCK) != 0) return Fail(EAGAIN);
        return Fail(EINVAL);  // blocking reads are not modelled: the driver never blocks
      }
      done->done = false;
      *b = done->info;
      return 0;
    }
    case VIDIOC_STREAMON:
      if (other_owner || bufs_.empty()) return Fail(EINVAL);
      if (config_.bandwidth_for_mjpeg_only && fourcc_ != V4L2_PIX_FMT_MJPEG) return Fail(ENOSPC);
      if (!streaming_) {
        streaming_ = true;
        stream_start_ns_ = drivers::MonotonicNowNs();
        next_frame_ = 0;
      }
      return 0;
    case VIDIOC_STREAMOFF:
      if (other_owner) return Fail(EINVAL);
      streaming_ = false;
      for (Buf& b : bufs_) b.queued = b.done = false;
      return 0;
    default:
      break;
  }
  return Fail(ENOTTY);
}

void* FakeV4l2::Mmap(std::size_t length, int /*prot*/, int flags, int fd, off_t offset) {
  std::lock_guard lock(mu_);
  if (fds_.count(fd) == 0 || fd != owner_ || (flags & MAP_SHARED) == 0) {
    errno = EINVAL;
    return MAP_FAILED;
  }
  const auto index = static_cast<std::size_t>(offset / 4096);
  if (offset % 4096 != 0 || index >= bufs_.size() || length != bufs_[index].memory.size()) {
    errno = EINVAL;
    return MAP_FAILED;
  }
  mapped_.push_back(bufs_[index].memory.data());
  return bufs_[index].memory.data();
}

int FakeV4l2::Munmap(void* address, std::size_t /*length*/) {
  std::lock_guard lock(mu_);
  auto it = std::find(mapped_.begin(), mapped_.end(), static_cast<std::uint8_t*>(address));
  if (it == mapped_.end()) return Fail(EINVAL);
  mapped_.erase(it);
  return 0;
}

int FakeV4l2::Poll(pollfd* fds, nfds_t count, int timeout_ms) {
  if (count != 1) return Fail(EINVAL);
  const std::int64_t deadline = drivers::MonotonicNowNs() + std::int64_t{timeout_ms} * 1'000'000;
  for (;;) {
    std::int64_t wake = deadline;
    {
      std::lock_guard lock(mu_);
      const std::int64_t now = drivers::MonotonicNowNs();
      Advance(now);
      fds[0].revents = 0;
      if (fds_.count(fds[0].fd) == 0) return Fail(EBADF);
      if (Dead(fds[0].fd)) {
        fds[0].revents = POLLERR;
        return 1;
      }
      if (std::any_of(bufs_.begin(), bufs_.end(), [](const Buf& b) { return b.done; })) {
        fds[0].revents = POLLIN;
        return 1;
      }
      if (now >= deadline) return 0;
      if (streaming_) wake = std::min(wake, FrameReadyNs(next_frame_));
    }
    std::this_thread::sleep_for(std::chrono::nanoseconds(
        std::max<std::int64_t>(wake - drivers::MonotonicNowNs(), 100'000)));
  }
}

}  // namespace pthead::test
