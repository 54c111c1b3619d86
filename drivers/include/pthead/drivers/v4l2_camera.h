// A V4L2 capture device (a USB camera, a frame grabber) streaming through
// mmap buffers, delivered as 8- or 16-bit grey.
//
// Every system call goes through V4l2Io, so tests run this driver against an
// in-process fake device (tests/drivers/fake_v4l2.h) with V4L2's semantics.
#pragma once

#include <linux/videodev2.h>
#include <poll.h>
#include <sys/types.h>

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "pthead/drivers/camera.h"

namespace pthead::drivers {

// The seam around the system calls the driver makes. Each returns what the
// system call would (-1 with errno set on failure).
class V4l2Io {
 public:
  virtual ~V4l2Io() = default;
  virtual int Open(const char* path, int flags) = 0;
  virtual int Close(int fd) = 0;
  virtual int Ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* Mmap(std::size_t length, int prot, int flags, int fd, off_t offset) = 0;
  virtual int Munmap(void* address, std::size_t length) = 0;
  virtual int Poll(pollfd* fds, nfds_t count, int timeout_ms) = 0;
};

// The real system calls.
std::shared_ptr<V4l2Io> SystemV4l2Io();

struct V4l2CameraConfig {
  std::string device = "/dev/video0";
  // pixel_format: "GREY", "Y16", "Y12", "Y10", "YUYV", "UYVY" or "MJPG";
  // empty picks the first of those the device offers, in that order
  // (uncompressed grey first). Y10 and Y12 come as 16-bit grey.
  CameraSettings settings;
};

class V4l2Camera : public Camera {
 public:
  // Opens the device, checks it captures and streams, and negotiates format,
  // size, frame rate, exposure and gain. Errors name the device and what it
  // refused.
  static Result<std::unique_ptr<V4l2Camera>> Open(V4l2CameraConfig config,
                                                  std::shared_ptr<V4l2Io> io = SystemV4l2Io());
  ~V4l2Camera() override;

  Status Start() override;
  Status Stop() override;
  // Takes buffers as they fill, dropping (and requeueing) every one exposed
  // before `after_ns`, and every damaged one (an error flag, a JPEG that
  // does not decode). Only a start-of-exposure stamp from a driver that
  // means it is taken at its word (less camera.latency_ms); any other
  // stamp, uvcvideo's included, is taken as that stamp less the exposure,
  // one frame period and camera.latency_ms; a stamp on the wall clock is
  // converted, one on no clock known is the moment of dequeueing. A frame is
  // never taken as fresher than it is.
  Result<Frame> FrameAfter(std::int64_t after_ns, std::chrono::milliseconds timeout) override;
  // FOCUS_ABSOLUTE, ZOOM_ABSOLUTE and IRIS_ABSOLUTE, where the device has them.
  Result<LensState> Lens() override;
  [[nodiscard]] std::string Describe() const override;

  [[nodiscard]] int Width() const { return width_; }
  [[nodiscard]] int Height() const { return height_; }
  [[nodiscard]] std::string PixelFormat() const;
  [[nodiscard]] double Fps() const { return fps_; }

 private:
  struct Buffer {
    void* data = nullptr;
    std::size_t length = 0;
  };
  V4l2Camera(V4l2CameraConfig config, std::shared_ptr<V4l2Io> io, int fd);
  int Xioctl(unsigned long request, void* arg);  // retries EINTR
  Error Fail(ErrorCode code, const std::string& what, int err) const;
  // The format, size, frame rate, exposure and gain of the config, in that
  // order (each step its own function).
  Status Negotiate();
  Status ChooseFormat();  // fourcc_: the config's, or the first readable one offered
  Status SetFormat();     // width_, height_, stride_
  Status SetFrameRate();  // fps_
  Status SetExposureAndGain();
  // Autofocus and automatic white balance off, the focus set or kept, and
  // digital zoom, pan and tilt back to their defaults, where the device has them.
  Status FixTheLens();
  bool HasControl(std::uint32_t id, v4l2_queryctrl* out);
  // Sets a control after checking its range; the value the device kept.
  Result<std::int32_t> SetControl(std::uint32_t id, std::int32_t value, const char* name);
  // The exposure time now: the one set, or the device's automatic one.
  std::int64_t ExposureNs();
  // When a dequeued buffer's exposure started, never later than it did.
  [[nodiscard]] std::int64_t ExposureStart(const v4l2_buffer& buf, std::int64_t exposure_ns,
                                           std::int64_t period_ns) const;
  Result<cv::Mat> Convert(const Buffer& buffer, std::size_t used) const;
  void Unmap();
  // The buffers mapped and queued, and STREAMON; needs mu_.
  Status StartStreaming();
  // After STREAMON's ENOSPC (the USB bus lacks the bandwidth): MJPG in place
  // of an uncompressed format the config did not ask for, else the error.
  Status FallBackToMjpg(const Error& refused);
  std::vector<std::uint32_t> offered_;  // the formats the device lists

  V4l2CameraConfig config_;
  std::shared_ptr<V4l2Io> io_;
  int fd_ = -1;
  std::string card_;
  std::uint32_t fourcc_ = 0;
  int width_ = 0, height_ = 0, stride_ = 0;
  double fps_ = 0;
  double exposure_us_ = 0;          // 0: unknown
  bool exposure_absolute_ = false;  // V4L2_CID_EXPOSURE_ABSOLUTE exists
  bool uvc_ = false;                // uvcvideo: its SOE stamps are first-packet arrivals
  std::int64_t latency_ns_ = 0;     // camera.latency_ms
  std::string notes_;               // for Describe: controls the device kept otherwise
  std::mutex mu_;
  bool streaming_ = false;
  bool bandwidth_refused_ = false;  // the last STREAMON failed with ENOSPC
  std::vector<Buffer> buffers_;
};

}  // namespace pthead::drivers
