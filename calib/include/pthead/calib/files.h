// The public file formats of docs/files.md: capture sessions
// (`session.json` in a folder) and calibration results (`calibration.json`).
//
// Readers reject what does not follow the format with an error naming the
// file, the JSON path of the bad member and what was expected; they ignore
// members they do not know. Writers write atomically (temporary file in the
// same folder, fsync, rename).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "pthead/calib/problem.h"
#include "pthead/calib/solver.h"
#include "pthead/files.h"
#include "pthead/result.h"

namespace pthead::calib {

inline constexpr const char* kSessionFormat = "pthead-session/1";
// The default bound on an image's pixels: above the largest machine-vision
// sensors in use (about 25 Mpx), far below what takes the memory of a small
// host.
inline constexpr std::int64_t kMaxImagePixels = 40'000'000;
inline constexpr const char* kCalibrationFormat = "pthead-calibration/1";
// A calibration.json is some 30 KB; a larger one is damaged or hostile.
inline constexpr std::uint64_t kMaxCalibrationBytes = 1u << 20;
// The largest rms_px a calibration may state.
inline constexpr double kMaxRmsPx = 1e6;

struct SessionView {
  enum class PoseForm { kSteps, kDegrees, kRigid };
  PoseForm pose_form = PoseForm::kSteps;
  long pan_steps = 0, tilt_steps = 0;  // kSteps
  double pan_deg = 0, tilt_deg = 0;    // kDegrees
  Rigid base_from_robot;               // kRigid
  std::string image;                   // relative to the session folder, or empty
  std::vector<Eigen::Vector3d> world;  // measured points, if any
  std::vector<Eigen::Vector2d> points;
  // How long the head was left to settle after the move (session.json:
  // settle_ms; the daemon's record, not used by the solve).
  std::optional<double> settle_ms;
};

// The most frames a view may average (session.json, calibration.json, the
// config's sequence.frames_per_view and calibrate's parameter).
inline constexpr int kMaxFramesPerView = 64;

struct Session {
  std::string created;  // ISO 8601 UTC
  Chart chart;
  ImageSize image_size;
  // Degrees a step on each axis (session.json: step_deg, or pan_step_deg
  // and tilt_step_deg where they differ).
  double pan_step_deg = 0.0072;
  double tilt_step_deg = 0.0072;
  // How many frames each view's `points` average (session.json:
  // frames_per_view, 1 to kMaxFramesPerView; the image is the first of them).
  int frames_per_view = 1;
  std::vector<SessionView> views;
  // What its views saw (session.json `target`): the chart, or (a scene
  // calibration's) the scene around the head, each view an image at its
  // pan-tilt angles and no points; `chart` is then the config's, unused.
  enum class Target { kChart, kScene };
  Target target = Target::kChart;
  // A scene's session: where its solve starts (session.json `scene.start`),
  // so that it solves offline as it did in the daemon.
  struct SceneStart {
    Intrinsics intrinsics;
    Rigid camera_from_robot;
    double offset_m = 0;                // the offset's length, held
    std::string offset_from;            // where that length came from
    double encoder_sigma_deg = 0.0072;  // the angle corrections' prior
    Kinematics kinematics;              // ideal, or axes from these values (optional)
  };
  std::optional<SceneStart> scene_start;
};

// The robot pose of a view per conventions.md's ideal kinematics (or as
// given, for a general robot).
Rigid BaseFromRobot(const Session& session, const SessionView& view);
// The angles of a pan-tilt view (steps times the axis' resolution, or
// degrees); none for a general robot pose.
std::optional<PanTilt> PanTiltOf(const Session& session, const SessionView& view);

Result<Session> ReadSession(const std::filesystem::path& session_json);
Status WriteSession(const Session& session, const std::filesystem::path& session_json);

// Finds a chessboard chart's inner corners, in the chart's order, in a view's
// image file whose header claims at most `max_image_pixels`, and checks the
// image's size against the session's: what a session of images needs beyond
// its JSON. pthead/calib/images.h's FindChartInImage does it with OpenCV.
using ChartFinder = std::function<Result<std::vector<Eigen::Vector2d>>(
    const std::filesystem::path& image, const Session& session, std::int64_t max_image_pixels)>;

// The solver's problem from a session: each view's `points`, or its chart
// found by `find` in its `image` (relative to `folder`). Views of images are
// found on threads of their own. With no `find`, a view of an image is
// refused with kInvalidArgument. (pthead/calib/images.h has the overload
// that finds with OpenCV.)
Result<Problem> BuildProblem(const Session& session, const std::filesystem::path& folder,
                             const ChartFinder& find,
                             std::int64_t max_image_pixels = kMaxImagePixels);

// A calibration result, as calibration.json holds it.
struct CalibrationFile {
  std::string created;
  ImageSize image_size;
  Solution solution;
  std::string session;  // the session folder it was solved from, if any
  // Frames averaged at each view (their corners; sequence.frames_per_view):
  // a verification of it averages as many.
  int frames_per_view = 1;
  // A calibration from planned views: the sigmas predicted before the head
  // moved (`predicted_stddev`, files.md; no covariance).
  std::optional<Uncertainty> predicted_stddev = std::nullopt;
  // The lens settings the camera reported when its views were taken
  // (`camera.lens`: "focus", "zoom", "iris", each in its control's units);
  // empty where it reported none.
  std::map<std::string, double> lens = {};
  // The verdict (`quality`, quality.h's ToJson) as it was given when the
  // calibration was made; null when it was not (another tool's file).
  nlohmann::json quality = nullptr;
  // A planned calibration of 6 views or more: its halves compared
  // (`halves`, compare.h's HalvesToJson); null when they were not.
  nlohmann::json halves = nullptr;
  // What it was calibrated on (`target`): a chart, or the scene the head
  // sees (scene.h), which gives no camera_from_world (written null; the
  // solution's is the identity then) and a `scene` member with its counts.
  enum class Target { kChart, kScene };
  Target target = Target::kChart;
  nlohmann::json scene = nullptr;
};

Status WriteCalibration(const CalibrationFile& result, const std::filesystem::path& file);
Result<CalibrationFile> ReadCalibration(const std::filesystem::path& file);
// The same from a document already parsed (its format checked), `file`
// naming it in errors.
Result<CalibrationFile> CalibrationFromDocument(const nlohmann::json& document,
                                                std::string_view file);
// The document itself, for the protocol (calibration.get).
std::string CalibrationToJson(const CalibrationFile& result);
// A calibration's `stddev` member (files.md) from the sigmas.
nlohmann::json StddevToJson(const Uncertainty& stddev, KinematicsModel kinematics);

}  // namespace pthead::calib
