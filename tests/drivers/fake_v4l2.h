// An in-process V4L2 capture device behind the driver's system-call seam,
// with the kernel's semantics for what the driver uses: formats adjusted to
// the nearest size, EINVAL at the end of lists and for unknown controls,
// EBUSY for a second user, EAGAIN from a non-blocking DQBUF with nothing
// done, a queue of buffers that fill at the frame rate and drop new frames
// while all are full, ENODEV after an unplug on every descriptor opened
// before it, and a node that comes back after a replug only once they are
// all closed (v4l2-dev.c frees a node's number at its last release; until
// then the camera would come back under another number). UVC mode plays the kernel's
// uvcvideo: start-of-exposure flagged buffers stamped when the frame's first
// packet arrives (uvc_queue.c, uvc_video.c), on the realtime clock if asked.
#pragma once

#include <linux/videodev2.h>

#include <cstdint>
#include <map>
#include <mutex>
#include <utility>
#include <vector>

#include "pthead/drivers/v4l2_camera.h"

namespace pthead::test {

struct FakeV4l2Config {
  std::vector<std::uint32_t> formats = {V4L2_PIX_FMT_YUYV, V4L2_PIX_FMT_GREY};
  std::vector<std::pair<int, int>> sizes = {{320, 240}, {640, 480}};
  double fps = 100;
  bool start_of_exposure_stamps = false;  // else end of frame, as most UVC cameras
  bool has_exposure = true;
  bool has_gain = true;
  bool capture = true;           // V4L2_CAP_VIDEO_CAPTURE
  int stride_pad = 16;           // bytes after each row
  int open_errno = 0;            // Open fails with this
  int frames_then_unplug = -1;   // after this many frames, the device is gone
  int frames_then_silence = -1;  // after this many frames, no more arrive
  // uvcvideo: driver "uvcvideo", flags SOE, stamped when the first packet
  // arrives, this long after the exposure ended (0: not UVC).
  int uvc_first_packet_ms = 0;
  bool realtime_stamps = false;   // uvcvideo's clock=realtime: stamps not monotonic
  bool exposure_absolute = true;  // else only V4L2_CID_EXPOSURE (device units)
  int exposure_step = 1;          // S_CTRL rounds to this step, as v4l2-ctrls does
  int corrupt_jpeg_every = 0;     // every n-th MJPEG frame does not decode
  int truncate_jpeg_every = 0;    // every n-th MJPEG frame ends early (its last packets lost)
  int jpeg_claims_side = 0;       // MJPEG frames' headers claim this many pixels a side
  bool multi_planar = false;      // V4L2_CAP_VIDEO_CAPTURE_MPLANE only
  // The USB bus has bandwidth for compressed video only: STREAMON of any
  // other format fails with ENOSPC, as xHCI's and EHCI's reservation does.
  bool bandwidth_for_mjpeg_only = false;
  // A webcam's lens controls, as uvcvideo maps them: continuous autofocus
  // (on by default, as webcams ship), focus 0..255 (default 30), digital
  // zoom 100..400 and pan and tilt, left by another program, and automatic
  // white balance. The image scales with focus and zoom; while autofocus is
  // on the focus hunts, a few steps each frame.
  bool has_lens_controls = true;
  int zoom_left = 100;       // ZOOM_ABSOLUTE as another program left it (default 100)
  int digital_pan_left = 0;  // PAN_ABSOLUTE, arc-seconds (default 0)
};

class FakeV4l2 : public drivers::V4l2Io {
 public:
  explicit FakeV4l2(FakeV4l2Config config);
  ~FakeV4l2() override;

  int Open(const char* path, int flags) override;
  int Close(int fd) override;
  int Ioctl(int fd, unsigned long request, void* arg) override;
  void* Mmap(std::size_t length, int prot, int flags, int fd, off_t offset) override;
  int Munmap(void* address, std::size_t length) override;
  int Poll(pollfd* fds, nfds_t count, int timeout_ms) override;

  // The grey level of pixel (x, y) in frame `sequence`, as every format encodes it.
  static std::uint8_t Pattern(std::uint32_t sequence, int x, int y);

  // The cable is pulled now (as frames_then_unplug does, but at a moment
  // the test chooses); Replug plugs the camera back in: a new device, its
  // frame count from 0.
  void Unplug();
  void Replug();
  // From now on the bus has bandwidth for MJPG only (or again for all).
  void LimitBandwidthToMjpeg(bool limited);

  int OpenFds() const;
  int Mapped() const;
  std::int32_t Control(std::uint32_t id) const;
  std::uint32_t FramesExposed() const;
  // When frame `sequence` truly started its exposure (CLOCK_MONOTONIC).
  std::int64_t ExposureStartNs(std::uint32_t sequence) const;

 private:
  struct Buf {
    std::vector<std::uint8_t> memory;
    bool queued = false;  // owned by the device, waiting to be filled
    bool done = false;    // filled, waiting for DQBUF
    v4l2_buffer info{};
  };
  void Advance(std::int64_t now);  // fills buffers for frames exposed by now
  [[nodiscard]] std::int64_t FrameReadyNs(std::uint32_t k) const;
  void Fill(Buf& b, std::uint32_t k);
  [[nodiscard]] bool Unplugged() const;   // the device is out now
  [[nodiscard]] bool Dead(int fd) const;  // `fd` was opened on a device now gone
  [[nodiscard]] bool ExposureControl(std::uint32_t id) const;
  [[nodiscard]] bool LensControl(std::uint32_t id) const;
  static v4l2_queryctrl LensRange(std::uint32_t id);
  [[nodiscard]] double Scale() const;  // needs mu_: the lens's image scale now
  static constexpr int kFocusDefault = 30;
  std::size_t FrameBytes() const;
  int Fail(int err);

  FakeV4l2Config config_;
  mutable std::mutex mu_;
  struct Fd {
    int flags = 0;
    int generation = 0;  // the plug-in it was opened on
  };
  std::map<int, Fd> fds_;
  bool unplugged_ = false;  // Unplug(), or frames_then_unplug struck
  int generation_ = 0;      // replugs so far
  int next_fd_ = 100;
  int owner_ = -1;  // the fd that holds the buffers
  std::uint32_t fourcc_;
  int width_, height_;
  std::uint32_t fps_num_ = 1, fps_den_;
  std::map<std::uint32_t, std::int32_t> controls_;
  std::vector<Buf> bufs_;
  std::vector<std::uint8_t*> mapped_;
  bool streaming_ = false;
  std::int64_t stream_start_ns_ = 0;
  std::uint32_t next_frame_ = 0;  // frames exposed so far
  std::uint32_t queue_order_ = 0;
};

}  // namespace pthead::test
