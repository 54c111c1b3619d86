#include "pthead/drivers/aravis_camera.h"

#include <arpa/inet.h>
#include <arv.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cstring>
#include <opencv2/imgproc.hpp>
#include <thread>
#include <utility>

namespace pthead::drivers {
namespace {

constexpr guint16 kGvcpPort = 3956;
// PFNC Mono12p (two pixels in three bytes, LSB first); Aravis 0.8.26 has no name for it.
constexpr std::uint32_t kMono12p = 0x010C0047u;

struct Format {
  const char* name;
  std::uint32_t pfnc;
};
constexpr Format kFormats[] = {
    {"Mono8", ARV_PIXEL_FORMAT_MONO_8},        {"Mono16", ARV_PIXEL_FORMAT_MONO_16},
    {"Mono12", ARV_PIXEL_FORMAT_MONO_12},      {"Mono12p", kMono12p},
    {"BayerRG8", ARV_PIXEL_FORMAT_BAYER_RG_8}, {"BayerGR8", ARV_PIXEL_FORMAT_BAYER_GR_8},
    {"BayerGB8", ARV_PIXEL_FORMAT_BAYER_GB_8}, {"BayerBG8", ARV_PIXEL_FORMAT_BAYER_BG_8}};
constexpr const char* kFormatNames =
    "Mono8, Mono16, Mono12, Mono12p, BayerRG8, BayerGR8, BayerGB8, BayerBG8";

const Format* FindFormat(const std::string& name) {
  for (const Format& f : kFormats) {
    if (name == f.name) return &f;
  }
  return nullptr;
}

// Takes ownership of a GError and returns its message.
std::string Take(GError* error) {
  if (error == nullptr) return "unknown error";
  std::string message = error->message;
  g_error_free(error);
  return message;
}

// The local address that routes to `device`: a connected UDP socket sends
// nothing, but the kernel picks the interface.
Result<std::string> InterfaceFor(const std::string& device) {
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(kGvcpPort);
  if (inet_pton(AF_INET, device.c_str(), &to.sin_addr) != 1) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "camera address \"" + device + "\" is not an IPv4 address");
  }
  const int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return MakeError(ErrorCode::kIo, "cannot open a UDP socket");
  sockaddr_in local{};
  socklen_t length = sizeof local;
  const bool ok = ::connect(fd, reinterpret_cast<const sockaddr*>(&to), sizeof to) == 0 &&
                  ::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &length) == 0;
  ::close(fd);
  if (!ok) {
    return MakeError(ErrorCode::kNotFound,
                     "no network interface routes to camera address " + device);
  }
  char text[INET_ADDRSTRLEN] = {};
  inet_ntop(AF_INET, &local.sin_addr, text, sizeof text);
  return std::string(text);
}

// Aravis stamps buffers with the host's wall clock (g_get_real_time) when
// the first packet arrives; frames carry CLOCK_MONOTONIC.
std::int64_t MonotonicFromRealtime(std::uint64_t realtime_ns) {
  timespec real{}, mono{};
  clock_gettime(CLOCK_REALTIME, &real);
  clock_gettime(CLOCK_MONOTONIC, &mono);
  const std::int64_t offset =
      (std::int64_t{real.tv_sec} - std::int64_t{mono.tv_sec}) * 1'000'000'000 +
      (real.tv_nsec - mono.tv_nsec);
  return static_cast<std::int64_t>(realtime_ns) - offset;
}

// The pixels of a checked buffer as grey (OpenCV may throw).
cv::Mat GreyFromBytes(std::uint32_t format, std::uint8_t* bytes, int width, int height,
                      std::size_t stride, std::size_t line) {
  switch (format) {
    case ARV_PIXEL_FORMAT_MONO_8:
      return cv::Mat(height, width, CV_8UC1, bytes, stride).clone();
    case ARV_PIXEL_FORMAT_MONO_16:
    case ARV_PIXEL_FORMAT_MONO_12: {          // Mono12: the low 12 bits of each 16-bit word
      cv::Mat grey(height, width, CV_16UC1);  // row by row: padding may be odd
      for (int y = 0; y < height; ++y) {
        std::memcpy(grey.ptr(y), bytes + static_cast<std::size_t>(y) * stride, line);
      }
      if (format == ARV_PIXEL_FORMAT_MONO_12) grey *= 16;
      return grey;
    }
    case kMono12p: {
      cv::Mat grey(height, width, CV_16UC1);
      for (int y = 0; y < height; ++y) {
        const std::uint8_t* in = bytes + static_cast<std::size_t>(y) * stride;
        auto* out = grey.ptr<std::uint16_t>(y);
        for (int x = 0; x < width; ++x) {
          const std::size_t bit = static_cast<std::size_t>(x) * 12;
          const std::uint8_t* b = in + bit / 8;
          const unsigned v = bit % 8 == 0 ? (b[0] | (b[1] & 0x0Fu) << 8) : (b[0] >> 4 | b[1] << 4);
          out[x] = static_cast<std::uint16_t>(v << 4);
        }
      }
      return grey;
    }
    default: {  // Bayer: the grey of the demosaiced colour
      // PFNC names the first two pixels of the first line, OpenCV the second
      // and third of the second: RGGB is PFNC's RG and OpenCV's BG.
      const int code = format == ARV_PIXEL_FORMAT_BAYER_RG_8   ? cv::COLOR_BayerBG2GRAY
                       : format == ARV_PIXEL_FORMAT_BAYER_GR_8 ? cv::COLOR_BayerGB2GRAY
                       : format == ARV_PIXEL_FORMAT_BAYER_GB_8 ? cv::COLOR_BayerGR2GRAY
                                                               : cv::COLOR_BayerRG2GRAY;
      cv::Mat grey;
      cv::cvtColor(cv::Mat(height, width, CV_8UC1, bytes, stride), grey, code);
      return grey;
    }
  }
}

}  // namespace

Result<cv::Mat> GreyFromGenicam(std::uint32_t format, const void* data, std::size_t size, int width,
                                int height, int x_padding) {
  const auto w = static_cast<std::size_t>(width), h = static_cast<std::size_t>(height);
  std::size_t line = 0;  // bytes of pixels in a line
  switch (format) {
    case ARV_PIXEL_FORMAT_MONO_8:
    case ARV_PIXEL_FORMAT_BAYER_RG_8:
    case ARV_PIXEL_FORMAT_BAYER_GR_8:
    case ARV_PIXEL_FORMAT_BAYER_GB_8:
    case ARV_PIXEL_FORMAT_BAYER_BG_8:
      line = w;
      break;
    case ARV_PIXEL_FORMAT_MONO_16:
    case ARV_PIXEL_FORMAT_MONO_12:
      line = 2 * w;
      break;
    case kMono12p:
      line = (w * 12 + 7) / 8;
      break;
    default:
      return MakeError(ErrorCode::kCamera, "delivered pixel format " + std::to_string(format) +
                                               ", which pthead does not read");
  }
  const std::size_t stride = line + static_cast<std::size_t>(std::max(0, x_padding));
  if (data == nullptr || width <= 0 || height <= 0 || size < stride * (h - 1) + line) {
    return MakeError(ErrorCode::kCamera, "delivered " + std::to_string(size) + " bytes for a " +
                                             std::to_string(width) + "x" + std::to_string(height) +
                                             " frame");
  }
  auto* bytes = static_cast<std::uint8_t*>(const_cast<void*>(data));
  try {
    return GreyFromBytes(format, bytes, width, height, stride, line);
  } catch (const cv::Exception& e) {
    return MakeError(ErrorCode::kCamera,
                     std::string("delivered a frame OpenCV cannot convert (") + e.what() + ")");
  }
}

struct AravisCamera::Handles {
  ArvCamera* camera = nullptr;
  ArvStream* stream = nullptr;
  ArvBuffer* kept = nullptr;  // free running: the newest frame, out of the pool (kept_mu_)
  gulong lost_handler = 0;
  ~Handles() {
    if (stream != nullptr) g_object_unref(stream);
    if (camera != nullptr) {
      if (lost_handler != 0)
        g_signal_handler_disconnect(arv_camera_get_device(camera), lost_handler);
      g_object_unref(camera);
    }
  }
};

AravisCamera::AravisCamera(AravisCameraConfig config)
    : config_(std::move(config)), h_(std::make_unique<Handles>()) {}

AravisCamera::~AravisCamera() { (void)Stop(); }

std::string AravisCamera::Name() const {
  return config_.address.empty() ? "camera " + config_.device_id : "camera at " + config_.address;
}

std::string AravisCamera::Describe() const {
  char fps[32];
  std::snprintf(fps, sizeof fps, "%.4g", fps_.load());
  std::string format = "?";
  for (const Format& f : kFormats) {
    if (f.pfnc == pixel_format_) format = f.name;
  }
  return "aravis " + (config_.address.empty() ? config_.device_id : config_.address) + " (" +
         model_ + ") " + std::to_string(width_) + "x" + std::to_string(height_) + " " + format +
         " " + fps + " fps" + (software_trigger_ ? ", software trigger" : ", free running") +
         (leftovers_.empty() ? "" : "; reset what was left set: " + leftovers_);
}

Result<std::unique_ptr<AravisCamera>> AravisCamera::Open(AravisCameraConfig config) {
  if (config.device_id.empty() == config.address.empty()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "an Aravis camera needs exactly one of device_id and address");
  }
  if (config.settings.buffers < 2 || config.settings.buffers > 64) {
    return MakeError(ErrorCode::kInvalidArgument, "camera buffers must be from 2 to 64");
  }
  std::unique_ptr<AravisCamera> self(new AravisCamera(std::move(config)));
  const AravisCameraConfig& c = self->config_;
  GError* error = nullptr;
  if (!c.address.empty()) {
    Result<std::string> local = InterfaceFor(c.address);
    if (!local) return local.error();
    GInetAddress* interface_address = g_inet_address_new_from_string(local->c_str());
    GInetAddress* device_address = g_inet_address_new_from_string(c.address.c_str());
    ArvDevice* device = arv_gv_device_new(interface_address, device_address, &error);
    g_object_unref(interface_address);
    g_object_unref(device_address);
    if (device == nullptr) {
      return MakeError(ErrorCode::kNotFound, self->Name() + " does not answer (" + Take(error) +
                                                 "); check its address, cable and power");
    }
    // Aravis takes control of the camera; another program's control leaves it read-only.
    const bool controller = arv_gv_device_is_controller(ARV_GV_DEVICE(device)) == TRUE;
    if (!controller) {
      g_object_unref(device);
      return MakeError(ErrorCode::kBusy, self->Name() +
                                             " is controlled by another program; close it (or "
                                             "wait for its heartbeat to lapse) and try again");
    }
    self->h_->camera = arv_camera_new_with_device(device, &error);
    g_object_unref(device);
  } else {
    self->h_->camera = arv_camera_new(c.device_id.c_str(), &error);
  }
  if (self->h_->camera == nullptr) {
    return MakeError(ErrorCode::kNotFound, self->Name() + " cannot be opened (" + Take(error) +
                                               "); check that it is connected");
  }
  self->h_->lost_handler = g_signal_connect_swapped(
      arv_camera_get_device(self->h_->camera), "control-lost",
      G_CALLBACK(+[](std::atomic<bool>* lost) { lost->store(true); }), &self->lost_);
  if (Status s = self->Configure(); !s) return s.error();
  return self;
}

namespace {

// An Aravis call that failed: the camera, what failed, and GError's words.
Error Failed(const std::string& camera, const std::string& what, GError* error) {
  return MakeError(ErrorCode::kCamera, camera + ": " + what + " (" + Take(error) + ")");
}

// Sets a control that must exist, within its bounds: `available`, `bounds`
// and `set` are Aravis' functions for it.
template <typename Available, typename Bounds, typename Set>
Status SetBounded(ArvCamera* cam, const std::string& camera, const char* name, double value,
                  Available available, Bounds bounds, Set set) {
  GError* error = nullptr;
  if (!available(cam, &error)) {
    if (error != nullptr) g_clear_error(&error);
    return MakeError(ErrorCode::kCamera, camera + ": has no " + std::string(name) +
                                             " control; leave it out of the config");
  }
  double lo = 0, hi = 0;
  bounds(cam, &lo, &hi, &error);
  if (error != nullptr)
    return Failed(camera, std::string("cannot read its ") + name + " range", error);
  if (value < lo || value > hi) {
    char text[128];
    std::snprintf(text, sizeof text, "%s %g is outside its range %g..%g", name, value, lo, hi);
    return MakeError(ErrorCode::kCamera, camera + ": " + text);
  }
  set(cam, value, &error);
  if (error != nullptr) return Failed(camera, std::string("refuses ") + name, error);
  return {};
}

}  // namespace

Status AravisCamera::Configure() {
  if (Status s = ConfigureFormat(); !s) return s;
  if (Status s = ResetLeftovers(); !s) return s;
  if (Status s = ConfigureRegion(); !s) return s;
  if (Status s = ConfigureControls(); !s) return s;
  return ConfigureTrigger();
}

Status AravisCamera::ConfigureFormat() {
  ArvCamera* cam = h_->camera;
  GError* error = nullptr;
  const char* model = arv_camera_get_model_name(cam, &error);
  if (error != nullptr) return Failed(Name(), "cannot read its model name", error);
  model_ = model != nullptr ? model : "";

  std::string format = config_.settings.pixel_format;
  if (format.empty()) {
    const char* current = arv_camera_get_pixel_format_as_string(cam, &error);
    if (error != nullptr) return Failed(Name(), "cannot read its pixel format", error);
    format = current != nullptr && FindFormat(current) != nullptr ? current : "Mono8";
  }
  const Format* f = FindFormat(format);
  if (f == nullptr) {
    return MakeError(
        ErrorCode::kInvalidArgument,
        "pixel format \"" + format + "\" is not one pthead reads (" + kFormatNames + ")");
  }
  arv_camera_set_pixel_format_from_string(cam, format.c_str(), &error);
  if (error != nullptr) return Failed(Name(), "refuses pixel format " + format, error);
  pixel_format_ = f->pfnc;
  mono16_ = f->pfnc == ARV_PIXEL_FORMAT_MONO_16 || f->pfnc == ARV_PIXEL_FORMAT_MONO_12 ||
            f->pfnc == kMono12p;
  return {};
}

Status AravisCamera::ResetLeftovers() {
  // What another program may have left set: binning and decimation change
  // the pixel a calibration measures in, a reversed image its axes, and
  // chunk data leaves Aravis 0.8 no image in the buffer ("0x0 frame"). Each
  // is set back to the sensor's plain image where the camera has it; what
  // was reset is said in Describe.
  ArvCamera* cam = h_->camera;
  GError* error = nullptr;
  std::vector<std::string> reset;
  if (arv_camera_is_binning_available(cam, nullptr)) {
    gint dx = 1, dy = 1;
    arv_camera_get_binning(cam, &dx, &dy, &error);
    if (error != nullptr) return Failed(Name(), "cannot read its binning", error);
    if (dx != 1 || dy != 1) {
      arv_camera_set_binning(cam, 1, 1, &error);
      if (error != nullptr) return Failed(Name(), "cannot set its binning to 1x1", error);
      reset.push_back("binning " + std::to_string(dx) + "x" + std::to_string(dy));
    }
  }
  for (const char* feature : {"DecimationHorizontal", "DecimationVertical"}) {
    if (!arv_camera_is_feature_available(cam, feature, nullptr)) continue;
    const gint64 v = arv_camera_get_integer(cam, feature, &error);
    if (error != nullptr) return Failed(Name(), std::string("cannot read ") + feature, error);
    if (v == 1) continue;
    arv_camera_set_integer(cam, feature, 1, &error);
    if (error != nullptr) return Failed(Name(), std::string("cannot set ") + feature, error);
    reset.push_back(std::string(feature) + " " + std::to_string(v));
  }
  for (const char* feature : {"ReverseX", "ReverseY", "ChunkModeActive"}) {
    if (!arv_camera_is_feature_available(cam, feature, nullptr)) continue;
    const gboolean on = arv_camera_get_boolean(cam, feature, &error);
    if (error != nullptr) return Failed(Name(), std::string("cannot read ") + feature, error);
    if (!on) continue;
    arv_camera_set_boolean(cam, feature, FALSE, &error);
    if (error != nullptr) return Failed(Name(), std::string("cannot turn off ") + feature, error);
    reset.push_back(feature);
  }
  for (const std::string& r : reset) leftovers_ += (leftovers_.empty() ? "" : ", ") + r;
  return {};
}

Status AravisCamera::ConfigureRegion() {
  ArvCamera* cam = h_->camera;
  const CameraSettings& want = config_.settings;
  GError* error = nullptr;
  if (want.width > 0 && want.height > 0) {
    arv_camera_set_region(cam, 0, 0, want.width, want.height, &error);
    if (error != nullptr) {
      return Failed(
          Name(),
          "refuses region " + std::to_string(want.width) + "x" + std::to_string(want.height),
          error);
    }
  }
  gint x = 0, y = 0;
  arv_camera_get_region(cam, &x, &y, &width_, &height_, &error);
  if (error != nullptr) return Failed(Name(), "cannot read its region", error);
  if (const std::string why = TooManyPixels(width_, height_, want); !why.empty()) {
    return MakeError(ErrorCode::kCamera, Name() + ": " + why);
  }
  if (want.width > 0 && (width_ != want.width || height_ != want.height)) {
    return MakeError(ErrorCode::kCamera, Name() + ": cannot deliver " + std::to_string(want.width) +
                                             "x" + std::to_string(want.height) + "; it gives " +
                                             std::to_string(width_) + "x" +
                                             std::to_string(height_));
  }
  return {};
}

Status AravisCamera::ConfigureControls() {
  ArvCamera* cam = h_->camera;
  const CameraSettings& want = config_.settings;
  if (want.fps > 0) {
    if (Status s =
            SetBounded(cam, Name(), "frame rate", want.fps, arv_camera_is_frame_rate_available,
                       arv_camera_get_frame_rate_bounds, arv_camera_set_frame_rate);
        !s) {
      return s;
    }
  }
  // Automatic exposure changes the exposure between views (and the frame's
  // age with it): off, as in the V4L2 driver, unless the config asks for it.
  if (!want.exposure_auto && arv_camera_is_exposure_auto_available(cam, nullptr)) {
    GError* error = nullptr;
    arv_camera_set_exposure_time_auto(cam, ARV_AUTO_OFF, &error);
    if (error != nullptr) return Failed(Name(), "cannot turn its automatic exposure off", error);
  }
  // An automatic focus changes the focal length between views (docs/drivers.md).
  if (arv_camera_is_feature_available(cam, "FocusAuto", nullptr)) {
    GError* error = nullptr;
    arv_camera_set_string(cam, "FocusAuto", "Off", &error);
    if (error != nullptr) return Failed(Name(), "cannot turn its automatic focus off", error);
  }
  if (want.exposure_us) {
    if (Status s = SetBounded(cam, Name(), "exposure", *want.exposure_us,
                              arv_camera_is_exposure_time_available,
                              arv_camera_get_exposure_time_bounds, arv_camera_set_exposure_time);
        !s) {
      return s;
    }
  }
  if (want.gain) {
    if (arv_camera_is_gain_auto_available(cam, nullptr)) {
      arv_camera_set_gain_auto(cam, ARV_AUTO_OFF, nullptr);
    }
    if (Status s = SetBounded(cam, Name(), "gain", *want.gain, arv_camera_is_gain_available,
                              arv_camera_get_gain_bounds, arv_camera_set_gain);
        !s) {
      return s;
    }
  }
  return ReadExposureAndRate();
}

Result<LensState> AravisCamera::Lens() {
  std::lock_guard lock(mu_);
  ArvCamera* cam = h_->camera;
  LensState lens;
  for (const auto& [what, feature] :
       {std::pair{"focus", "FocusStepper"}, std::pair{"zoom", "FocalLengthStepper"},
        std::pair{"iris", "ApertureStepper"}}) {
    if (!arv_camera_is_feature_available(cam, feature, nullptr)) continue;
    GError* error = nullptr;
    const gint64 value = arv_camera_get_integer(cam, feature, &error);
    if (error != nullptr) return Failed(Name(), std::string("cannot read ") + feature, error);
    lens.push_back({what, feature, static_cast<double>(value)});
  }
  return lens;
}

Status AravisCamera::ReadExposureAndRate() {
  ArvCamera* cam = h_->camera;
  GError* error = nullptr;
  const double fps = arv_camera_get_frame_rate(cam, &error);
  if (error != nullptr) return Failed(Name(), "cannot read its frame rate", error);
  const double exposure_us = arv_camera_get_exposure_time(cam, &error);
  if (error != nullptr) return Failed(Name(), "cannot read its exposure time", error);
  fps_ = fps;
  exposure_us_ = exposure_us;
  return {};
}

Status AravisCamera::ConfigureTrigger() {
  ArvCamera* cam = h_->camera;
  GError* error = nullptr;
  const std::string& want = config_.trigger;
  if (want != "auto" && want != "software" && want != "free") {
    return MakeError(ErrorCode::kInvalidArgument,
                     "camera trigger \"" + want + "\" is not auto, software or free");
  }
  // A camera left waiting for a trigger (by another program) gives only timeouts.
  arv_camera_clear_triggers(cam, &error);
  if (error != nullptr) {
    return MakeError(ErrorCode::kCamera,
                     Name() + ": cannot clear its triggers (" + Take(error) + ")");
  }
  const bool has_software = arv_camera_is_software_trigger_supported(cam, &error) == TRUE;
  if (error != nullptr) g_clear_error(&error);
  if (want == "software" && !has_software) {
    return MakeError(ErrorCode::kCamera,
                     Name() + ": has no software trigger; set camera.trigger to \"free\"");
  }
  software_trigger_ = want != "free" && has_software;
  if (software_trigger_) {
    arv_camera_set_trigger(cam, "Software", &error);
    if (error != nullptr) {
      return MakeError(ErrorCode::kCamera, Name() + ": refuses a software trigger (" + Take(error) +
                                               "); set camera.trigger to \"free\"");
    }
  }
  return {};
}

std::string AravisCamera::Statistics() const {
  if (h_->stream == nullptr) return "";
  guint64 completed = 0, failures = 0, underruns = 0;
  arv_stream_get_statistics(h_->stream, &completed, &failures, &underruns);
  return "; the stream has " + std::to_string(completed) + " frames completed, " +
         std::to_string(failures) + " failed (missing packets, timeouts), " +
         std::to_string(underruns) + " lost for want of a free buffer";
}

Status AravisCamera::Start() {
  std::lock_guard lock(mu_);
  if (streaming_) return {};
  ArvCamera* cam = h_->camera;
  GError* error = nullptr;
  auto failed = [&](const std::string& what) {
    return MakeError(lost_ ? ErrorCode::kDeviceGone : ErrorCode::kCamera,
                     Name() + ": " + what + " (" + Take(error) + ")");
  };
  if (arv_camera_is_gv_device(cam)) {
    // Loopback and most direct links carry jumbo frames poorly: fit the path.
    arv_camera_gv_auto_packet_size(cam, nullptr);
  }
  const guint payload = arv_camera_get_payload(cam, &error);
  if (error != nullptr) return failed("cannot read its payload size");
  h_->stream = arv_camera_create_stream(cam, nullptr, nullptr, &error);
  if (h_->stream == nullptr) return failed("cannot open a stream");
  for (int i = 0; i < config_.settings.buffers; ++i) {
    arv_stream_push_buffer(h_->stream, arv_buffer_new_allocate(payload));
  }
  arv_camera_set_acquisition_mode(cam, ARV_ACQUISITION_MODE_CONTINUOUS, &error);
  if (error == nullptr) arv_camera_start_acquisition(cam, &error);
  if (error != nullptr) {
    g_clear_object(&h_->stream);
    return failed("cannot start acquisition");
  }
  streaming_ = true;
  if (!software_trigger_) {
    {
      std::lock_guard kept_lock(kept_mu_);
      draining_ = true;
    }
    drain_ = std::thread([this] { Drain(); });
  }
  return {};
}

// Free running, the stream is emptied as frames arrive: each good frame
// replaces the one kept, which goes back to the pool, so the pool always has
// free buffers and the camera never holds frames back.
void AravisCamera::Drain() {
  std::unique_lock lock(kept_mu_);
  while (draining_) {
    lock.unlock();
    ArvBuffer* buffer = arv_stream_timeout_pop_buffer(h_->stream, 50'000);  // us
    lock.lock();
    if (buffer == nullptr) continue;
    if (arv_buffer_get_status(buffer) != ARV_BUFFER_STATUS_SUCCESS) {
      arv_stream_push_buffer(h_->stream, buffer);  // damaged: back to the pool
      continue;
    }
    if (h_->kept != nullptr) arv_stream_push_buffer(h_->stream, h_->kept);
    h_->kept = buffer;
    kept_cv_.notify_all();
  }
}

Status AravisCamera::Stop() {
  std::lock_guard lock(mu_);
  if (!streaming_) return {};
  streaming_ = false;
  if (drain_.joinable()) {
    {
      std::lock_guard kept_lock(kept_mu_);
      draining_ = false;
    }
    drain_.join();
    if (h_->kept != nullptr) arv_stream_push_buffer(h_->stream, h_->kept);
    h_->kept = nullptr;
  }
  GError* error = nullptr;
  // A gone camera would make each command wait out its GVCP retries.
  if (!lost_) arv_camera_stop_acquisition(h_->camera, &error);
  g_clear_object(&h_->stream);  // its thread stops, its buffers go
  if (error != nullptr && !lost_) {
    return MakeError(ErrorCode::kCamera,
                     Name() + ": cannot stop acquisition (" + Take(error) + ")");
  }
  if (error != nullptr) g_error_free(error);
  return {};
}

Error AravisCamera::Gone() const {
  return MakeError(ErrorCode::kDeviceGone,
                   Name() + ": the camera stopped answering; check its cable and power");
}

bool AravisCamera::StillAnswers() {
  GError* error = nullptr;
  (void)arv_camera_get_frame_rate(h_->camera, &error);
  if (error == nullptr && !lost_) return true;
  if (error != nullptr) g_error_free(error);
  lost_ = true;
  return false;
}

// A software trigger exposes the frame on command: after `after_ns`, and
// after whatever the stream still holds went back to the pool.
Status AravisCamera::Trigger(std::int64_t after_ns, std::int64_t deadline_ns,
                             std::chrono::milliseconds timeout, std::int64_t* triggered_ns) {
  while (ArvBuffer* stale = arv_stream_try_pop_buffer(h_->stream)) {
    arv_stream_push_buffer(h_->stream, stale);
  }
  if (const std::int64_t wait = std::min(after_ns, deadline_ns) - MonotonicNowNs(); wait > 0) {
    std::this_thread::sleep_for(std::chrono::nanoseconds(wait));
  }
  if (MonotonicNowNs() < after_ns) {
    return MakeError(ErrorCode::kTimeout, Name() + ": delivered no fresh frame within " +
                                              std::to_string(timeout.count()) + " ms" +
                                              Statistics());
  }
  *triggered_ns = MonotonicNowNs();
  GError* error = nullptr;
  arv_camera_software_trigger(h_->camera, &error);
  if (error == nullptr) return {};
  // A command that timed out already says the camera is gone.
  const bool silent =
      error->domain == ARV_DEVICE_ERROR &&
      (error->code == ARV_DEVICE_ERROR_TIMEOUT || error->code == ARV_DEVICE_ERROR_TRANSFER_ERROR ||
       error->code == ARV_DEVICE_ERROR_NOT_CONNECTED);
  const std::string why = Take(error);
  if (silent) lost_ = true;
  if (silent || !StillAnswers()) return Gone();
  return MakeError(ErrorCode::kCamera, Name() + ": refuses the software trigger (" + why + ")");
}

namespace {

// A buffer's image as grey, where it has the size configured.
Result<cv::Mat> ImageOf(ArvBuffer* buffer, int width, int height) {
  size_t size = 0;
  const void* data = arv_buffer_get_image_data(buffer, &size);
  const int w = arv_buffer_get_image_width(buffer);
  const int h = arv_buffer_get_image_height(buffer);
  gint x_padding = 0, y_padding = 0;
  arv_buffer_get_image_padding(buffer, &x_padding, &y_padding);
  if (w != width || h != height) {
    return MakeError(ErrorCode::kCamera, "delivered a " + std::to_string(w) + "x" +
                                             std::to_string(h) + " frame, expected " +
                                             std::to_string(width) + "x" + std::to_string(height));
  }
  return GreyFromGenicam(arv_buffer_get_image_pixel_format(buffer), data, size, w, h, x_padding);
}

}  // namespace

Result<Frame> AravisCamera::FrameAfter(std::int64_t after_ns, std::chrono::milliseconds timeout) {
  std::lock_guard lock(mu_);
  if (!streaming_) {
    return MakeError(ErrorCode::kCamera, Name() + ": is not streaming; call Start first");
  }
  const std::int64_t deadline = MonotonicNowNs() + timeout.count() * 1'000'000;
  // Read back now: an exposure left automatic, or a rate the bandwidth
  // limits, changes after Configure, and a frame must not pass for fresher
  // than it is.
  // A camera that cannot be read has stopped answering (StillAnswers' test).
  if (lost_) return Gone();
  if (Status s = ReadExposureAndRate(); !s) {
    lost_ = true;
    return Gone();
  }
  const auto lead_ns = static_cast<std::int64_t>(exposure_us_ * 1000 + (fps_ > 0 ? 1e9 / fps_ : 0) +
                                                 config_.settings.latency_ms.value_or(0) * 1e6);
  std::int64_t triggered_ns = 0;
  if (software_trigger_) {
    if (Status s = Trigger(after_ns, deadline, timeout, &triggered_ns); !s) return s.error();
  }
  // The next buffer: from the stream when triggered; free running, the
  // newest the drain kept, taken out of its hands.
  auto next = [&](std::int64_t left_ns) -> ArvBuffer* {
    if (software_trigger_) {
      return arv_stream_timeout_pop_buffer(h_->stream, static_cast<guint64>(left_ns / 1000));
    }
    std::unique_lock kept_lock(kept_mu_);
    kept_cv_.wait_for(kept_lock, std::chrono::nanoseconds(left_ns),
                      [&] { return h_->kept != nullptr; });
    return std::exchange(h_->kept, nullptr);
  };
  for (;;) {
    if (lost_) return Gone();
    const std::int64_t left_ns = deadline - MonotonicNowNs();
    ArvBuffer* buffer = left_ns > 0 ? next(left_ns) : nullptr;
    if (buffer == nullptr) {
      if (MonotonicNowNs() < deadline) continue;
      if (!StillAnswers()) return Gone();  // silent: slow, or gone?
      return MakeError(ErrorCode::kTimeout, Name() + ": delivered no fresh frame within " +
                                                std::to_string(timeout.count()) + " ms" +
                                                Statistics());
    }
    const std::int64_t arrived = MonotonicFromRealtime(arv_buffer_get_system_timestamp(buffer));
    const bool ok = arv_buffer_get_status(buffer) == ARV_BUFFER_STATUS_SUCCESS;
    // Triggered, a frame is exposed after its trigger; free running, it is
    // taken as exposed one exposure, one frame period and the latency early.
    const std::int64_t start = software_trigger_ ? triggered_ns : arrived - lead_ns;
    const bool fresh = software_trigger_ ? arrived >= triggered_ns : start >= after_ns;
    if (!ok || !fresh) {
      arv_stream_push_buffer(h_->stream, buffer);  // damaged or stale: back to the pool
      if (!ok && software_trigger_) {
        // That frame is lost: another.
        if (Status s = Trigger(after_ns, deadline, timeout, &triggered_ns); !s) return s.error();
      }
      continue;
    }
    Result<cv::Mat> image = ImageOf(buffer, width_, height_);
    const guint64 id = arv_buffer_get_frame_id(buffer);
    arv_stream_push_buffer(h_->stream, buffer);
    if (!image) return image.error().With(Name());
    return Frame{std::move(*image), start, id};
  }
}

}  // namespace pthead::drivers
