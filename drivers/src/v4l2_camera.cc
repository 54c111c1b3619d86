#include "pthead/drivers/v4l2_camera.h"

#include "pthead/image/codec.h"
#include "pthead/image/header.h"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>

namespace pthead::drivers {
namespace {

// usb_cam issue 75 measured 150 ms from exposure to the frame; Pupil issue
// 152, 36 to 128 ms to a whole frame.
constexpr double kUvcLatencyMs = 100;

class SystemIo : public V4l2Io {
 public:
  int Open(const char* path, int flags) override { return ::open(path, flags); }
  int Close(int fd) override { return ::close(fd); }
  int Ioctl(int fd, unsigned long request, void* arg) override { return ::ioctl(fd, request, arg); }
  void* Mmap(std::size_t length, int prot, int flags, int fd, off_t offset) override {
    return ::mmap(nullptr, length, prot, flags, fd, offset);
  }
  int Munmap(void* address, std::size_t length) override { return ::munmap(address, length); }
  int Poll(pollfd* fds, nfds_t count, int timeout_ms) override {
    return ::poll(fds, count, timeout_ms);
  }
};

// The formats we take, best first: uncompressed grey, then what webcams
// offer. Each is delivered as grey.
constexpr std::uint32_t kPreferred[] = {V4L2_PIX_FMT_GREY, V4L2_PIX_FMT_Y16,  V4L2_PIX_FMT_Y12,
                                        V4L2_PIX_FMT_Y10,  V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_UYVY,
                                        V4L2_PIX_FMT_MJPEG};
constexpr const char* kReadable = "GREY, Y16, Y12, Y10, YUYV, UYVY, MJPG";

std::string FourccName(std::uint32_t f) {
  std::string s;
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((f >> (8 * i)) & 0xff);
    if (c != ' ' && c != '\0') s += c;
  }
  return s;
}

Result<std::uint32_t> FourccFromName(const std::string& name) {
  for (std::uint32_t f : kPreferred) {
    if (FourccName(f) == name) return f;
  }
  if (name == "MJPEG") return V4L2_PIX_FMT_MJPEG;
  return MakeError(ErrorCode::kInvalidArgument,
                   "pixel format \"" + name + "\" is not one pthead reads (" + kReadable + ")");
}

bool IsV4l2Gone(int err) { return err == ENODEV || err == EIO || err == ENXIO; }

}  // namespace

std::shared_ptr<V4l2Io> SystemV4l2Io() { return std::make_shared<SystemIo>(); }

V4l2Camera::V4l2Camera(V4l2CameraConfig config, std::shared_ptr<V4l2Io> io, int fd)
    : config_(std::move(config)), io_(std::move(io)), fd_(fd) {}

V4l2Camera::~V4l2Camera() {
  (void)Stop();
  if (fd_ >= 0) io_->Close(fd_);
}

Error V4l2Camera::Fail(ErrorCode code, const std::string& what, int err) const {
  if (IsV4l2Gone(err)) code = ErrorCode::kDeviceGone;
  std::string message = config_.device + ": " + what;
  if (err != 0) message += " (" + std::string(std::strerror(err)) + ")";
  if (code == ErrorCode::kDeviceGone) message += "; check that the camera is plugged in";
  return MakeError(code, message);
}

int V4l2Camera::Xioctl(unsigned long request, void* arg) {
  int r = 0;
  do {
    r = io_->Ioctl(fd_, request, arg);
  } while (r < 0 && errno == EINTR);
  return r;
}

Result<std::unique_ptr<V4l2Camera>> V4l2Camera::Open(V4l2CameraConfig config,
                                                     std::shared_ptr<V4l2Io> io) {
  if (config.settings.buffers < 2 || config.settings.buffers > 32) {
    return MakeError(ErrorCode::kInvalidArgument, "camera buffers must be from 2 to 32");
  }
  const int fd = io->Open(config.device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int err = errno;
    ErrorCode code = ErrorCode::kCamera;
    std::string hint;
    if (err == ENOENT) {
      code = ErrorCode::kNotFound;
      hint = "; is the camera plugged in, and is this its device?";
    } else if (err == EACCES) {
      hint = "; is the daemon's user in the video group?";
    } else if (err == EBUSY) {
      code = ErrorCode::kBusy;
      hint = "; another program is using the camera";
    }
    return MakeError(code, config.device + ": cannot open (" + std::strerror(err) + ")" + hint);
  }
  std::unique_ptr<V4l2Camera> camera(new V4l2Camera(std::move(config), std::move(io), fd));
  v4l2_capability cap{};
  if (camera->Xioctl(VIDIOC_QUERYCAP, &cap) < 0) {
    return camera->Fail(ErrorCode::kCamera, "is not a V4L2 device (VIDIOC_QUERYCAP failed)", errno);
  }
  const std::uint32_t caps =
      (cap.capabilities & V4L2_CAP_DEVICE_CAPS) != 0 ? cap.device_caps : cap.capabilities;
  camera->card_ = reinterpret_cast<const char*>(cap.card);
  camera->uvc_ = std::string(reinterpret_cast<const char*>(cap.driver)) == "uvcvideo";
  camera->latency_ns_ = static_cast<std::int64_t>(
      camera->config_.settings.latency_ms.value_or(camera->uvc_ ? kUvcLatencyMs : 0) * 1e6);
  if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0 && (caps & V4L2_CAP_VIDEO_CAPTURE_MPLANE) != 0) {
    return camera->Fail(ErrorCode::kCamera,
                        "is a multi-planar device (V4L2_CAP_VIDEO_CAPTURE_MPLANE), which pthead "
                        "does not read; use a single-planar capture node",
                        0);
  }
  if ((caps & V4L2_CAP_VIDEO_CAPTURE) == 0) {
    return camera->Fail(ErrorCode::kCamera, "does not capture video (no V4L2_CAP_VIDEO_CAPTURE)",
                        0);
  }
  if ((caps & V4L2_CAP_STREAMING) == 0) {
    return camera->Fail(ErrorCode::kCamera, "does not stream (no V4L2_CAP_STREAMING)", 0);
  }
  if (Status s = camera->Negotiate(); !s) return s.error();
  return camera;
}

Status V4l2Camera::Negotiate() {
  if (Status s = ChooseFormat(); !s) return s;
  if (Status s = SetFormat(); !s) return s;
  if (Status s = SetFrameRate(); !s) return s;
  if (Status s = SetExposureAndGain(); !s) return s;
  return FixTheLens();
}

bool V4l2Camera::HasControl(std::uint32_t id, v4l2_queryctrl* out) {
  v4l2_queryctrl query{};
  query.id = id;
  if (Xioctl(VIDIOC_QUERYCTRL, &query) < 0 || (query.flags & V4L2_CTRL_FLAG_DISABLED) != 0) {
    return false;
  }
  if (out != nullptr) *out = query;
  return true;
}

Status V4l2Camera::FixTheLens() {
  // Each of these changes the focal length or the distortion between views
  // and sessions (docs/drivers.md): continuous autofocus off (and the focus
  // set, or kept), digital zoom, pan and tilt back to their defaults, and
  // automatic white balance off. Only where the device has the control.
  std::vector<std::string> fixed;
  if (HasControl(V4L2_CID_FOCUS_AUTO, nullptr)) {
    if (auto s = SetControl(V4L2_CID_FOCUS_AUTO, 0, "continuous autofocus"); !s) return s.error();
    fixed.push_back("autofocus off");
  }
  if (config_.settings.focus) {
    auto kept = SetControl(V4L2_CID_FOCUS_ABSOLUTE, *config_.settings.focus, "focus");
    if (!kept) return kept.error();
    fixed.push_back("focus " + std::to_string(*kept));
  }
  for (const auto& [id, name] :
       {std::pair<std::uint32_t, const char*>{V4L2_CID_ZOOM_ABSOLUTE, "zoom"},
        std::pair<std::uint32_t, const char*>{V4L2_CID_PAN_ABSOLUTE, "digital pan"},
        std::pair<std::uint32_t, const char*>{V4L2_CID_TILT_ABSOLUTE, "digital tilt"}}) {
    v4l2_queryctrl query{};
    if (!HasControl(id, &query)) continue;
    v4l2_control now{};
    now.id = id;
    if (Xioctl(VIDIOC_G_CTRL, &now) < 0 || now.value == query.default_value) continue;
    if (auto s = SetControl(id, query.default_value, name); !s) return s.error();
    fixed.push_back(std::string(name) + " " + std::to_string(now.value) + " reset to " +
                    std::to_string(query.default_value));
  }
  if (HasControl(V4L2_CID_AUTO_WHITE_BALANCE, nullptr)) {
    if (auto s = SetControl(V4L2_CID_AUTO_WHITE_BALANCE, 0, "automatic white balance"); !s) {
      return s.error();
    }
  }
  for (const std::string& f : fixed) notes_ += "; " + f;
  return {};
}

Result<LensState> V4l2Camera::Lens() {
  LensState lens;
  for (const auto& [id, what, control] : {std::tuple<std::uint32_t, const char*, const char*>{
                                              V4L2_CID_FOCUS_ABSOLUTE, "focus", "FOCUS_ABSOLUTE"},
                                          std::tuple<std::uint32_t, const char*, const char*>{
                                              V4L2_CID_ZOOM_ABSOLUTE, "zoom", "ZOOM_ABSOLUTE"},
                                          std::tuple<std::uint32_t, const char*, const char*>{
                                              V4L2_CID_IRIS_ABSOLUTE, "iris", "IRIS_ABSOLUTE"}}) {
    if (!HasControl(id, nullptr)) continue;
    v4l2_control now{};
    now.id = id;
    if (Xioctl(VIDIOC_G_CTRL, &now) < 0) {
      return Fail(ErrorCode::kCamera, std::string("cannot read its ") + what, errno);
    }
    lens.push_back({what, control, static_cast<double>(now.value)});
  }
  return lens;
}

Status V4l2Camera::ChooseFormat() {
  const CameraSettings& want = config_.settings;
  // The formats the device offers.
  std::vector<std::uint32_t>& offered = offered_;
  offered.clear();
  for (std::uint32_t i = 0;; ++i) {
    v4l2_fmtdesc desc{};
    desc.index = i;
    desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Xioctl(VIDIOC_ENUM_FMT, &desc) < 0) {
      if (errno == EINVAL) break;  // the end of the list
      return Fail(ErrorCode::kCamera, "cannot list its formats", errno);
    }
    offered.push_back(desc.pixelformat);
  }
  auto has = [&](std::uint32_t f) {
    return std::find(offered.begin(), offered.end(), f) != offered.end();
  };
  std::string offered_names;
  for (std::uint32_t f : offered)
    offered_names += (offered_names.empty() ? "" : ", ") + FourccName(f);
  if (!want.pixel_format.empty()) {
    Result<std::uint32_t> f = FourccFromName(want.pixel_format);
    if (!f) return f.error();
    if (!has(*f)) {
      return Fail(ErrorCode::kCamera,
                  "does not offer " + want.pixel_format + " (it offers " + offered_names + ")", 0);
    }
    fourcc_ = *f;
  } else {
    for (std::uint32_t f : kPreferred) {
      if (has(f)) {
        fourcc_ = f;
        break;
      }
    }
    if (fourcc_ == 0) {
      return Fail(ErrorCode::kCamera,
                  "offers no format pthead reads (it offers " + offered_names + "; pthead reads " +
                      kReadable + ")",
                  0);
    }
  }
  return {};
}

Status V4l2Camera::SetFormat() {
  const CameraSettings& want = config_.settings;
  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (Xioctl(VIDIOC_G_FMT, &fmt) < 0)
    return Fail(ErrorCode::kCamera, "cannot read its format", errno);
  fmt.fmt.pix.pixelformat = fourcc_;
  if (want.width > 0 && want.height > 0) {
    fmt.fmt.pix.width = static_cast<std::uint32_t>(want.width);
    fmt.fmt.pix.height = static_cast<std::uint32_t>(want.height);
  }
  fmt.fmt.pix.field = V4L2_FIELD_NONE;
  if (Xioctl(VIDIOC_S_FMT, &fmt) < 0) {
    return Fail(errno == EBUSY ? ErrorCode::kBusy : ErrorCode::kCamera,
                "refuses format " + FourccName(fourcc_), errno);
  }
  // S_FMT adjusts to what the device can do; calibration needs the size asked for.
  if (fmt.fmt.pix.pixelformat != fourcc_) {
    return Fail(ErrorCode::kCamera,
                "answered " + FourccName(fmt.fmt.pix.pixelformat) + " to " + FourccName(fourcc_),
                0);
  }
  width_ = static_cast<int>(fmt.fmt.pix.width);
  height_ = static_cast<int>(fmt.fmt.pix.height);
  stride_ = static_cast<int>(fmt.fmt.pix.bytesperline);
  if (const std::string why = TooManyPixels(width_, height_, want); !why.empty()) {
    return Fail(ErrorCode::kCamera, why, 0);
  }
  if (want.width > 0 && want.height > 0 && (width_ != want.width || height_ != want.height)) {
    return Fail(ErrorCode::kCamera,
                "cannot deliver " + std::to_string(want.width) + "x" + std::to_string(want.height) +
                    " " + FourccName(fourcc_) + "; its nearest is " + std::to_string(width_) + "x" +
                    std::to_string(height_),
                0);
  }
  const int bytes_per_pixel = fourcc_ == V4L2_PIX_FMT_GREY ? 1 : 2;
  if (fourcc_ != V4L2_PIX_FMT_MJPEG && stride_ < width_ * bytes_per_pixel) {
    stride_ = width_ * bytes_per_pixel;
  }
  return {};
}

Status V4l2Camera::SetFrameRate() {
  const CameraSettings& want = config_.settings;
  // Frame rate, where the device lets us choose it.
  v4l2_streamparm parm{};
  parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (Xioctl(VIDIOC_G_PARM, &parm) == 0) {
    if (want.fps > 0) {
      if ((parm.parm.capture.capability & V4L2_CAP_TIMEPERFRAME) == 0) {
        return Fail(ErrorCode::kCamera, "does not let its frame rate be set", 0);
      }
      parm.parm.capture.timeperframe.numerator = 1000;
      parm.parm.capture.timeperframe.denominator =
          static_cast<std::uint32_t>(std::lround(want.fps * 1000));
      if (Xioctl(VIDIOC_S_PARM, &parm) < 0) {
        return Fail(ErrorCode::kCamera, "refuses frame rate " + std::to_string(want.fps), errno);
      }
    }
    const v4l2_fract& t = parm.parm.capture.timeperframe;
    if (t.numerator > 0) fps_ = static_cast<double>(t.denominator) / t.numerator;
  }
  return {};
}

Status V4l2Camera::SetExposureAndGain() {
  const CameraSettings& want = config_.settings;
  v4l2_queryctrl absolute{};
  absolute.id = V4L2_CID_EXPOSURE_ABSOLUTE;
  exposure_absolute_ =
      Xioctl(VIDIOC_QUERYCTRL, &absolute) == 0 && (absolute.flags & V4L2_CTRL_FLAG_DISABLED) == 0;
  if (want.exposure_us) {
    // Manual exposure first, then its time in units of 100 us; a device
    // without EXPOSURE_ABSOLUTE gets V4L2_CID_EXPOSURE, in units it defines.
    if (auto s = SetControl(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL, "exposure mode"); !s) {
      return s.error();
    }
    const auto value = static_cast<std::int32_t>(std::lround(*want.exposure_us / 100.0));
    auto kept = SetControl(exposure_absolute_ ? V4L2_CID_EXPOSURE_ABSOLUTE : V4L2_CID_EXPOSURE,
                           value, "exposure");
    if (!kept) return kept.error();
    if (exposure_absolute_) {
      exposure_us_ = *kept * 100.0;
    } else {
      notes_ += "; exposure set through V4L2_CID_EXPOSURE, in the device's own units";
    }
    if (*kept != value) {
      notes_ += "; exposure " + std::to_string(value) + " asked, the device keeps " +
                std::to_string(*kept);
    }
  }
  if (want.gain) {
    const auto value = static_cast<std::int32_t>(std::lround(*want.gain));
    auto kept = SetControl(V4L2_CID_GAIN, value, "gain");
    if (!kept) return kept.error();
    if (*kept != value) {
      notes_ +=
          "; gain " + std::to_string(value) + " asked, the device keeps " + std::to_string(*kept);
    }
  }
  return {};
}

Result<std::int32_t> V4l2Camera::SetControl(std::uint32_t id, std::int32_t value,
                                            const char* name) {
  v4l2_queryctrl query{};
  query.id = id;
  if (Xioctl(VIDIOC_QUERYCTRL, &query) < 0 || (query.flags & V4L2_CTRL_FLAG_DISABLED) != 0) {
    return Fail(ErrorCode::kCamera,
                std::string("has no ") + name + " control; leave it out of the config", 0);
  }
  if (value < query.minimum || value > query.maximum) {
    return Fail(ErrorCode::kCamera,
                std::string(name) + " " + std::to_string(value) + " is outside its range " +
                    std::to_string(query.minimum) + ".." + std::to_string(query.maximum),
                0);
  }
  v4l2_control control{};
  control.id = id;
  control.value = value;
  if (Xioctl(VIDIOC_S_CTRL, &control) < 0) {
    return Fail(ErrorCode::kCamera, std::string("refuses ") + name + " " + std::to_string(value),
                errno);
  }
  // Devices round to a step or clamp: what it kept is what counts.
  if (Xioctl(VIDIOC_G_CTRL, &control) < 0) return value;
  return control.value;
}

std::int64_t V4l2Camera::ExposureNs() {
  if (config_.settings.exposure_us && exposure_us_ > 0) {
    return static_cast<std::int64_t>(exposure_us_ * 1000);
  }
  // Automatic exposure changes: read it back. Unknown: at most a frame period.
  v4l2_control control{};
  control.id = V4L2_CID_EXPOSURE_ABSOLUTE;
  if (exposure_absolute_ && Xioctl(VIDIOC_G_CTRL, &control) == 0 && control.value > 0) {
    return std::int64_t{control.value} * 100'000;
  }
  return fps_ > 0 ? static_cast<std::int64_t>(1e9 / fps_) : 0;
}

std::string V4l2Camera::PixelFormat() const { return FourccName(fourcc_); }

std::string V4l2Camera::Describe() const {
  char fps[32];
  std::snprintf(fps, sizeof fps, "%.4g", fps_);
  return "v4l2 " + config_.device + " (" + card_ + ") " + std::to_string(width_) + "x" +
         std::to_string(height_) + " " + FourccName(fourcc_) + " " + fps + " fps" + notes_;
}

void V4l2Camera::Unmap() {
  for (Buffer& b : buffers_) {
    if (b.data != nullptr) io_->Munmap(b.data, b.length);
  }
  buffers_.clear();
}

Status V4l2Camera::Start() {
  std::lock_guard lock(mu_);
  if (streaming_) return {};
  Status started = StartStreaming();
  if (!started && started.error().code == ErrorCode::kCamera && bandwidth_refused_) {
    return FallBackToMjpg(started.error());
  }
  return started;
}

Status V4l2Camera::FallBackToMjpg(const Error& refused) {
  bandwidth_refused_ = false;
  const bool offered =
      std::find(offered_.begin(), offered_.end(), V4L2_PIX_FMT_MJPEG) != offered_.end();
  if (!config_.settings.pixel_format.empty() || fourcc_ == V4L2_PIX_FMT_MJPEG || !offered) {
    return refused;
  }
  // MJPG takes a fraction of the bus: the same size and rate, compressed.
  v4l2_requestbuffers none{};
  none.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  none.memory = V4L2_MEMORY_MMAP;
  (void)Xioctl(VIDIOC_REQBUFS, &none);  // count 0 frees them
  const std::uint32_t was = fourcc_;
  fourcc_ = V4L2_PIX_FMT_MJPEG;
  if (Status s = SetFormat(); !s) return refused;
  if (Status s = SetFrameRate(); !s) return refused;
  if (Status s = StartStreaming(); !s) return s;
  notes_ += std::string(notes_.empty() ? "" : "; ") +
            "MJPG: the USB bus lacked the bandwidth for " + FourccName(was);
  return {};
}

Status V4l2Camera::StartStreaming() {
  v4l2_requestbuffers req{};
  req.count = static_cast<std::uint32_t>(config_.settings.buffers);
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  if (Xioctl(VIDIOC_REQBUFS, &req) < 0) {
    return Fail(errno == EBUSY ? ErrorCode::kBusy : ErrorCode::kCamera,
                "cannot allocate streaming buffers", errno);
  }
  if (req.count < 2) {
    return Fail(ErrorCode::kCamera, "gave " + std::to_string(req.count) + " buffer(s), need 2", 0);
  }
  for (std::uint32_t i = 0; i < req.count; ++i) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    buf.index = i;
    if (Xioctl(VIDIOC_QUERYBUF, &buf) < 0) {
      const int err = errno;
      Unmap();
      return Fail(ErrorCode::kCamera, "cannot query buffer " + std::to_string(i), err);
    }
    void* data = io_->Mmap(buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_,
                           static_cast<off_t>(buf.m.offset));
    if (data == MAP_FAILED) {
      const int err = errno;
      Unmap();
      return Fail(ErrorCode::kCamera, "cannot map buffer " + std::to_string(i), err);
    }
    buffers_.push_back({data, buf.length});
    if (Xioctl(VIDIOC_QBUF, &buf) < 0) {
      const int err = errno;
      Unmap();
      return Fail(ErrorCode::kCamera, "cannot queue buffer " + std::to_string(i), err);
    }
  }
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (Xioctl(VIDIOC_STREAMON, &type) < 0) {
    const int err = errno;
    Unmap();
    if (err == ENOSPC) {
      // The host controller could not reserve the isochronous bandwidth
      // (xHCI: "Not enough bandwidth for new device state"): not a disk.
      bandwidth_refused_ = true;
      char rate[32];
      std::snprintf(rate, sizeof rate, "%g", fps_);
      return Fail(ErrorCode::kCamera,
                  "not enough USB bandwidth for " + std::to_string(width_) + "x" +
                      std::to_string(height_) + " " + FourccName(fourcc_) + " at " + rate +
                      " fps (VIDIOC_STREAMON said ENOSPC, \"No space left on device\", which is "
                      "about the USB bus, not a disk): use MJPG (camera.pixel_format), a lower "
                      "resolution or frame rate, or another USB port, on a bus of its own",
                  0);
    }
    return Fail(ErrorCode::kCamera, "cannot start streaming", err);
  }
  streaming_ = true;
  return {};
}

Status V4l2Camera::Stop() {
  std::lock_guard lock(mu_);
  if (!streaming_) return {};
  streaming_ = false;
  v4l2_buf_type type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  const int r = Xioctl(VIDIOC_STREAMOFF, &type);
  const int err = errno;
  Unmap();
  v4l2_requestbuffers req{};
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_MMAP;
  (void)Xioctl(VIDIOC_REQBUFS, &req);  // count 0 frees them
  if (r < 0) return Fail(ErrorCode::kCamera, "cannot stop streaming", err);
  return {};
}

Result<cv::Mat> V4l2Camera::Convert(const Buffer& buffer, std::size_t used) const {
  const auto* data = static_cast<const std::uint8_t*>(buffer.data);
  const auto stride = static_cast<std::size_t>(stride_);
  const auto rows = static_cast<std::size_t>(height_);
  switch (fourcc_) {
    case V4L2_PIX_FMT_GREY:
    case V4L2_PIX_FMT_Y16:
    case V4L2_PIX_FMT_Y12:
    case V4L2_PIX_FMT_Y10:
    case V4L2_PIX_FMT_YUYV:
    case V4L2_PIX_FMT_UYVY: {
      if (used < stride * rows) {
        return Fail(ErrorCode::kCamera,
                    "delivered a short frame (" + std::to_string(used) + " of " +
                        std::to_string(stride * rows) + " bytes)",
                    0);
      }
      if (fourcc_ == V4L2_PIX_FMT_GREY) {
        return cv::Mat(height_, width_, CV_8UC1, const_cast<std::uint8_t*>(data), stride).clone();
      }
      if (fourcc_ == V4L2_PIX_FMT_Y16) {  // little-endian, as the host
        return cv::Mat(height_, width_, CV_16UC1, const_cast<std::uint8_t*>(data), stride).clone();
      }
      if (fourcc_ == V4L2_PIX_FMT_Y10 || fourcc_ == V4L2_PIX_FMT_Y12) {
        // The low 10 or 12 bits of little-endian words, scaled to 16 bits.
        const cv::Mat words(height_, width_, CV_16UC1, const_cast<std::uint8_t*>(data), stride);
        cv::Mat grey;
        words.convertTo(grey, CV_16UC1, fourcc_ == V4L2_PIX_FMT_Y10 ? 64.0 : 16.0);
        return grey;
      }
      // YUYV, UYVY: the luma of each pixel.
      const std::size_t luma = fourcc_ == V4L2_PIX_FMT_UYVY ? 1 : 0;
      cv::Mat grey(height_, width_, CV_8UC1);
      for (int y = 0; y < height_; ++y) {
        const std::uint8_t* row = data + static_cast<std::size_t>(y) * stride;
        auto* out = grey.ptr<std::uint8_t>(y);
        for (int x = 0; x < width_; ++x) out[x] = row[2 * static_cast<std::size_t>(x) + luma];
      }
      return grey;
    }
    case V4L2_PIX_FMT_MJPEG: {
      // Its header is checked first: a frame claiming another size is not
      // decoded (it could claim any).
      const auto size = image::ImageSizeFromHeader(
          std::string_view(reinterpret_cast<const char*>(data), static_cast<std::size_t>(used)));
      if (!size || *size != image::PixelSize{width_, height_}) {
        return Fail(
            ErrorCode::kCamera,
            "delivered a JPEG frame that " +
                (size ? "claims " + std::to_string(size->width) + "x" +
                            std::to_string(size->height) + " pixels, not the " +
                            std::to_string(width_) + "x" + std::to_string(height_) + " negotiated"
                      : "does not decode (" + size.error().message + ")"),
            0);
      }
      auto grey = image::DecodeJpegGrey(
          std::string_view(reinterpret_cast<const char*>(data), static_cast<std::size_t>(used)));
      if (!grey || grey->cols != width_ || grey->rows != height_) {
        return Fail(ErrorCode::kCamera, "delivered a JPEG frame that does not decode", 0);
      }
      return *grey;
    }
    default:
      break;
  }
  return Fail(ErrorCode::kInternal, "no conversion for " + FourccName(fourcc_), 0);
}

std::int64_t V4l2Camera::ExposureStart(const v4l2_buffer& buf, std::int64_t exposure_ns,
                                       std::int64_t period_ns) const {
  const std::int64_t now = MonotonicNowNs();
  std::int64_t stamp = static_cast<std::int64_t>(buf.timestamp.tv_sec) * 1'000'000'000 +
                       static_cast<std::int64_t>(buf.timestamp.tv_usec) * 1000;
  // A stamp on another clock (uvcvideo loaded with clock=realtime still says
  // MONOTONIC) is in the future or before boot. One on the wall clock of the
  // last 10 s is converted; any other, the frame is stamped as dequeued
  // (which a slow wake-up makes later than the truth).
  const bool monotonic =
      (buf.flags & V4L2_BUF_FLAG_TIMESTAMP_MASK) == V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC &&
      stamp > 0 && stamp <= now + 1'000'000;
  if (!monotonic) {
    timespec real{};
    clock_gettime(CLOCK_REALTIME, &real);
    const std::int64_t real_now = std::int64_t{real.tv_sec} * 1'000'000'000 + real.tv_nsec;
    const bool wall_clock = stamp <= real_now + 1'000'000 && stamp >= real_now - 10'000'000'000;
    stamp = wall_clock ? stamp - (real_now - now) : now;
  }
  // Only a trusted start-of-exposure stamp is taken at its word: uvcvideo
  // flags SOE but stamps the first packet's arrival (uvc_video.c).
  const bool soe = (buf.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
  if (soe && monotonic && !uvc_) return stamp - latency_ns_;
  return stamp - exposure_ns - period_ns - latency_ns_;
}

Result<Frame> V4l2Camera::FrameAfter(std::int64_t after_ns, std::chrono::milliseconds timeout) {
  std::lock_guard lock(mu_);
  if (!streaming_) return Fail(ErrorCode::kCamera, "is not streaming; call Start first", 0);
  const std::int64_t deadline = MonotonicNowNs() + timeout.count() * 1'000'000;
  const auto period_ns = fps_ > 0 ? static_cast<std::int64_t>(1e9 / fps_) : 0;
  const std::int64_t exposure_ns = ExposureNs();
  int undecodable = 0;
  std::string why_undecodable;  // the last one's
  for (;;) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (Xioctl(VIDIOC_DQBUF, &buf) < 0) {
      if (errno != EAGAIN) return Fail(ErrorCode::kCamera, "cannot take a frame", errno);
      const std::int64_t left_ns = deadline - MonotonicNowNs();
      if (left_ns <= 0) {
        return Fail(ErrorCode::kTimeout,
                    "delivered no fresh frame within " + std::to_string(timeout.count()) + " ms" +
                        (undecodable > 0 ? " (" + std::to_string(undecodable) +
                                               " frames did not decode, the last: " +
                                               why_undecodable + "; a bad USB link?)"
                                         : ""),
                    0);
      }
      pollfd pfd{fd_, POLLIN, 0};
      const int r = io_->Poll(&pfd, 1, static_cast<int>((left_ns + 999'999) / 1'000'000));
      if (r < 0 && errno != EINTR) return Fail(ErrorCode::kCamera, "poll failed", errno);
      if (r > 0 && (pfd.revents & (POLLERR | POLLHUP | POLLNVAL)) != 0) {
        return Fail(ErrorCode::kDeviceGone, "stopped answering", ENODEV);
      }
      continue;
    }
    const std::int64_t start = ExposureStart(buf, exposure_ns, period_ns);
    Result<cv::Mat> image = [&]() -> Result<cv::Mat> {
      if (buf.index >= buffers_.size()) {
        return Fail(ErrorCode::kInternal, "returned unknown buffer " + std::to_string(buf.index),
                    0);
      }
      if ((buf.flags & V4L2_BUF_FLAG_ERROR) != 0 || start < after_ns) return cv::Mat();
      return Convert(buffers_[buf.index], buf.bytesused);
    }();
    if (Xioctl(VIDIOC_QBUF, &buf) < 0)
      return Fail(ErrorCode::kCamera, "cannot requeue a buffer", errno);
    if (!image && fourcc_ == V4L2_PIX_FMT_MJPEG && image.error().code == ErrorCode::kCamera) {
      ++undecodable;  // a corrupt JPEG is dropped as a damaged buffer is
      why_undecodable = image.error().message;
      continue;
    }
    if (!image) return image.error();
    if (image->empty()) continue;  // stale or damaged: dropped
    return Frame{std::move(*image), start, buf.sequence};
  }
}

}  // namespace pthead::drivers
