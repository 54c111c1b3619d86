// pthead-calibrate's images module: all that the tool does with images
// (OpenCV's detection, image files, the reports' Cairo charts), built as a
// shared module (pthead-calibrate-images.so) that the tool loads with
// dlopen only when it needs it. A solve of measured points then loads
// neither OpenCV nor Cairo, and takes a third of the time a process linked
// with them takes to start (bench/startup_bench).
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/calib/scene_result.h"
#include "pthead/calib/verify.h"
#include "pthead/result.h"

namespace pthead::tools {

// The module's entry, which the tool checks before it calls anything: a
// module of another build is refused, not called.
inline constexpr int kImagesModuleVersion = 2;
inline constexpr const char* kImagesModuleEntry = "pthead_calibrate_images_module";

struct ImagesModule {
  int version = kImagesModuleVersion;
  const char* pthead_version = nullptr;  // pthead/version.h's kVersion
  // A calib::ChartFinder: calib::FindChartInImage.
  calib::ChartFinder find_chart;
  // The HTML report of a solve or a verification, written into `dir`
  // (report::Write), with the session's images from `folder`: its index file.
  std::function<Result<std::filesystem::path>(const calib::CalibrationFile&, const calib::Problem&,
                                              const calib::Session&, const std::filesystem::path&,
                                              const std::filesystem::path&)>
      calibration_report;
  std::function<Result<std::filesystem::path>(
      const calib::Verification&, const calib::CalibrationFile&,
      const std::vector<calib::VerifyView>&, const calib::Session&, const std::filesystem::path&,
      const std::filesystem::path&)>
      verification_report;
  // `pthead-calibrate detect`'s answer for a cols x rows chessboard in an
  // image: {"found": true, "points": [[u, v], ...]} or {"found": false,
  // "reason": ...}; an error where the image cannot be read.
  std::function<Result<nlohmann::json>(const std::filesystem::path&, int, int, std::int64_t)>
      detect;
  // A scene session's calibration (calib::CalibrateSceneSession).
  std::function<Result<calib::SceneCalibration>(const calib::Session&, const std::filesystem::path&,
                                                std::int64_t)>
      calibrate_scene;
};

// The module beside the tool (PTHEAD_IMAGES_MODULE, relative to the tool's
// own folder), loaded on the first call and kept; an error that names the
// file and what to do where it is missing or of another build.
Result<const ImagesModule*> LoadImagesModule();

}  // namespace pthead::tools
