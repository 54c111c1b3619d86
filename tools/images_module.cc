// The images module (images_module.h): pthead-calibrate-images.so.
#include "images_module.h"

#include "pthead/calib/detect.h"
#include "pthead/calib/images.h"
#include "pthead/calib/scene.h"
#include "pthead/image/file.h"
#include "pthead/report/report.h"
#include "pthead/version.h"

namespace pthead::tools {
namespace {

Result<std::filesystem::path> CalibrationReport(const calib::CalibrationFile& file,
                                                const calib::Problem& problem,
                                                const calib::Session& session,
                                                const std::filesystem::path& folder,
                                                const std::filesystem::path& dir) {
  auto images = report::SessionImages(session, folder);
  if (!images) return images.error();
  return report::Write(report::CalibrationReport(file, problem, session.chart, *images), dir);
}

Result<std::filesystem::path> VerificationReport(const calib::Verification& verification,
                                                 const calib::CalibrationFile& file,
                                                 const std::vector<calib::VerifyView>& views,
                                                 const calib::Session& session,
                                                 const std::filesystem::path& folder,
                                                 const std::filesystem::path& dir) {
  auto images = report::SessionImages(session, folder);
  if (!images) return images.error();
  return report::Write(
      report::VerificationReport(verification, file, views, session.chart, *images), dir);
}

Result<nlohmann::json> Detect(const std::filesystem::path& path, int cols, int rows,
                              std::int64_t max_pixels) {
  auto read = image::ReadImage(path, max_pixels);
  if (!read) return read.error();
  auto corners = calib::DetectChessboard(*read, cols, rows);
  nlohmann::json out;
  if (corners) {
    out["found"] = true;
    out["points"] = nlohmann::json::array();
    for (const auto& c : *corners) out["points"].push_back({c.x(), c.y()});
  } else if (corners.error().code == ErrorCode::kChartNotFound) {
    out = {{"found", false}, {"reason", corners.error().message}};
  } else {
    return MakeError(corners.error().code, path.string() + ": " + corners.error().message);
  }
  return out;
}

}  // namespace
}  // namespace pthead::tools

extern "C" __attribute__((visibility("default"))) const pthead::tools::ImagesModule*
pthead_calibrate_images_module() {
  static const pthead::tools::ImagesModule module{
      pthead::tools::kImagesModuleVersion, pthead::kVersion,
      pthead::calib::FindChartInImage,     pthead::tools::CalibrationReport,
      pthead::tools::VerificationReport,   pthead::tools::Detect,
      pthead::calib::CalibrateSceneSession};
  return &module;
}
