// The report of a calibration or a verification: a folder a user opens in a
// browser, with no network needed.
//
//   DIR/index.html      the numbers (parameters with their sigmas, warnings,
//                       the solver's summary, or the verdict) and the pictures
//   DIR/view-K.png      each view annotated (OpenCV drawing): the corners
//                       found, the model's projections, the residual vectors
//                       magnified (the scale printed on the image), the
//                       chart's axes
//   DIR/residuals.svg   every residual of every view, coloured by view (Cairo)
//   DIR/rms.svg         each view's RMS as a bar (Cairo)
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/calib/quality.h"
#include "pthead/calib/scene_check.h"
#include "pthead/calib/verify.h"
#include "pthead/result.h"

namespace pthead::report {

// One view as the report draws it.
struct ReportView {
  std::string caption;                     // "view 0: pan 0.000 deg, tilt 5.004 deg"
  cv::Mat image;                           // the frame (8 or 16 bits); empty: a blank canvas
  std::vector<Eigen::Vector2d> measured;   // the corners found
  std::vector<Eigen::Vector2d> predicted;  // where the model puts them
  // The chart's origin and the ends of its x and y axes, projected (three
  // points), or none.
  std::vector<Eigen::Vector2d> axes;
  double rms_px = 0;
  std::optional<double> expected_rms_px;  // a verification's
};

struct PointingMap {
  calib::UncertaintyMap map;  // degrees, columns over pan, rows from the highest tilt down
  std::array<double, 2> pan_deg{}, tilt_deg{};  // the range: min, max
  std::vector<Eigen::Vector2d> views_deg;       // each view's pan and tilt
};

struct Report {
  std::string title;
  std::optional<std::string> verdict;  // a verification's sentence, or a calibration's quality
  bool verdict_ok = true;
  std::string verdict_class;  // "ok", "usable" or "bad"; empty: from verdict_ok
  // The numbers, as rows of a table: a name and its value, formatted.
  std::vector<std::pair<std::string, std::string>> numbers;
  std::vector<std::string> warnings;
  calib::ImageSize image_size;
  std::vector<ReportView> views;
  double rms_px = 0;  // over all views
  // A calibration's projection uncertainty over the image (at its
  // quality's range), drawn with the views' corners; none for a verification.
  std::optional<calib::UncertaintyMap> uncertainty;
  // And its pointing uncertainty over the unit's range, with each view's angles.
  std::optional<PointingMap> pointing;
};

// The report of a calibration solved from `problem` (on `chart`), with each
// view's image (`images[k]`, or none).
Report CalibrationReport(const calib::CalibrationFile& calibration, const calib::Problem& problem,
                         const calib::Chart& chart, const std::vector<cv::Mat>& images);
// The report of `verification` of `calibration` on `views` (the ones
// verified, in order), with their images.
Report VerificationReport(const calib::Verification& verification,
                          const calib::CalibrationFile& calibration,
                          const std::vector<calib::VerifyView>& views, const calib::Chart& chart,
                          const std::vector<cv::Mat>& images);

// The report of a calibration on the scene (its target scene): the
// numbers, the scene's, the verdict and the maps, and each view at
// `angles` with its features.
Report SceneCalibrationReport(const calib::CalibrationFile& calibration,
                              const std::vector<calib::PanTilt>& angles,
                              const std::vector<std::vector<Eigen::Vector2d>>& features,
                              const std::vector<cv::Mat>& images);
// The report of a check on the scene (calib/scene_check.h) of `calibration`:
// the verdict, the estimated change, the checks before it (`history`: a
// session and what it found, oldest first), and each pose's features where
// they are now against where the reference saw them.
Report SceneCheckReport(const calib::SceneCheck& check, const calib::CalibrationFile& calibration,
                        const std::vector<calib::SceneCheckPose>& poses,
                        const std::vector<cv::Mat>& images,
                        const std::vector<std::pair<std::string, std::string>>& history);

// The images of a session read from its folder (empty where a view has none).
Result<std::vector<cv::Mat>> SessionImages(const calib::Session& session,
                                           const std::filesystem::path& folder);

// Writes the report into `dir` (created if needed; files in it replaced,
// each atomically); returns the path of its index.html.
Result<std::filesystem::path> Write(const Report& report, const std::filesystem::path& dir);

}  // namespace pthead::report
