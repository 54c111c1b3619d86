#include "pthead/report/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <future>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "charts.h"
#include "pthead/calib/pointing.h"
#include "pthead/image/codec.h"
#include "pthead/image/file.h"

namespace pthead::report {

namespace fs = std::filesystem;

namespace {

std::string Fixed(double v, int digits) {
  char text[64];
  std::snprintf(text, sizeof text, "%.*f", digits, v);
  return text;
}

std::string WithSigma(double v, double sigma, int digits, bool has_sigma) {
  return has_sigma ? Fixed(v, digits) + " &plusmn; " + Fixed(sigma, digits) : Fixed(v, digits);
}

std::string Triple(const Eigen::Vector3d& v, const Eigen::Vector3d& sigma, int digits,
                   bool has_sigma) {
  std::string out;
  for (int i = 0; i < 3; ++i) {
    out += (i ? ", " : "") + WithSigma(v(i), sigma(i), digits, has_sigma);
  }
  return out;
}

std::string Escape(const std::string& text) {
  std::string out;
  for (char c : text) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

// The chart's origin and the ends of its axes, in the world frame: three
// squares of a chessboard, a third of a points chart's extent.
std::vector<Eigen::Vector3d> AxisPoints(const calib::Chart& chart) {
  double length = 3 * chart.square_size_m;
  if (chart.type != calib::Chart::Type::kChessboard) {
    double extent = 0;
    for (const Eigen::Vector3d& p : chart.points) extent = std::max(extent, p.head<2>().norm());
    length = extent / 3;
  }
  return {Eigen::Vector3d::Zero(), Eigen::Vector3d(length, 0, 0), Eigen::Vector3d(0, length, 0)};
}

std::vector<Eigen::Vector2d> ProjectAll(const calib::Intrinsics& k, const calib::Rigid& T,
                                        const std::vector<Eigen::Vector3d>& world) {
  std::vector<Eigen::Vector2d> out;
  for (const Eigen::Vector3d& w : world) out.push_back(calib::Project(k, T * w));
  return out;
}

std::string Angles(const std::optional<calib::PanTilt>& a) {
  if (!a) return "a general robot pose";
  return "pan " + Fixed(calib::RadToDeg(a->pan_rad), 3) + " deg, tilt " +
         Fixed(calib::RadToDeg(a->tilt_rad), 3) + " deg";
}

// The largest of 1, 2 and 5 times a power of ten at most `x` (at least 1e-6).
double NiceFloor(double x) {
  if (!(x > 1e-6)) return 1e-6;
  const double p = std::pow(10.0, std::floor(std::log10(x)));
  for (double m : {5.0, 2.0, 1.0}) {
    if (m * p <= x * (1 + 1e-12)) return m * p;
  }
  return p;
}

// The frame as 8-bit colour to draw on; a grey canvas without one.
cv::Mat Canvas(const cv::Mat& image, calib::ImageSize size) {
  if (image.empty()) {
    return cv::Mat(std::max(size.height, 1), std::max(size.width, 1), CV_8UC3,
                   cv::Scalar(96, 96, 96));
  }
  cv::Mat eight;
  if (image.depth() == CV_16U) {
    image.convertTo(eight, CV_8U, 1.0 / 256);
  } else {
    eight = image;
  }
  cv::Mat out;
  if (eight.channels() == 1) {
    cv::cvtColor(eight, out, cv::COLOR_GRAY2BGR);
  } else {
    out = eight.clone();
  }
  return out;
}

// The legend: the magnification and a bar of a round number of pixels, in
// a black box at the image's corner that covers the fewest of the view's
// points (bottom left when none does).
void DrawLegend(cv::Mat& img, const ReportView& v, double magnification, double unit) {
  const int thick = static_cast<int>(std::lround(unit));
  const double bar_px = NiceFloor(120 * unit / magnification);
  const int bar = static_cast<int>(std::lround(bar_px * magnification));
  char text[160];
  std::snprintf(text, sizeof text, "residuals x%g; bar: %g px", magnification, bar_px);
  int baseline = 0;
  const cv::Size words =
      cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, 0.7 * unit, thick, &baseline);
  const int margin = static_cast<int>(12 * unit);
  const int width = std::max(words.width, bar) + 12;
  const int height = words.height + static_cast<int>(24 * unit) + baseline + 6;
  // Bottom left, bottom right, top left, top right.
  const int bottom = img.rows - static_cast<int>(16 * unit) + baseline + 6 - height;
  const cv::Point corners[] = {{margin - 6, bottom},
                               {img.cols - margin - width, bottom},
                               {margin - 6, margin},
                               {img.cols - margin - width, margin}};
  cv::Rect box(corners[0], cv::Size(width, height));
  size_t fewest = std::numeric_limits<size_t>::max();
  for (const cv::Point& c : corners) {
    const cv::Rect candidate(c, cv::Size(width, height));
    const cv::Rect around(c - cv::Point(margin, margin),
                          cv::Size(width + 2 * margin, height + 2 * margin));
    size_t covered = 0;
    for (const auto* points : {&v.measured, &v.predicted}) {
      for (const Eigen::Vector2d& p : *points) {
        covered += around.contains(cv::Point(static_cast<int>(p.x()), static_cast<int>(p.y())));
      }
    }
    if (covered < fewest) {
      fewest = covered;
      box = candidate;
    }
  }
  cv::rectangle(img, box, cv::Scalar(0, 0, 0), cv::FILLED);
  const int x0 = box.x + 6, y0 = box.y + box.height - baseline - 6;
  const int bar_y = y0 - words.height - static_cast<int>(12 * unit);
  cv::line(img, cv::Point(x0, bar_y), cv::Point(x0 + bar, bar_y), cv::Scalar(0, 120, 255),
           3 * thick);
  cv::putText(img, text, cv::Point(x0, y0), cv::FONT_HERSHEY_SIMPLEX, 0.7 * unit,
              cv::Scalar(255, 255, 255), thick, cv::LINE_AA);
}

// The annotated view: corners found (green rings), the model's projections
// (red crosses), residuals from each projection magnified (orange), the
// chart's axes (x blue, y magenta), and the magnification with a scale bar.
cv::Mat Annotate(const ReportView& v, calib::ImageSize size) {
  cv::Mat img = Canvas(v.image, size);
  const double unit = std::max(1.0, img.cols / 1280.0);  // line and text size
  const int thick = static_cast<int>(std::lround(unit));
  constexpr int kShift = 4;  // sub-pixel drawing: coordinates times 16
  auto at = [](const Eigen::Vector2d& p) {
    return cv::Point(static_cast<int>(std::lround(p.x() * 16)),
                     static_cast<int>(std::lround(p.y() * 16)));
  };
  double largest = 0;
  const size_t n = std::min(v.measured.size(), v.predicted.size());
  for (size_t j = 0; j < n; ++j)
    largest = std::max(largest, (v.measured[j] - v.predicted[j]).norm());
  // Magnified so that the largest residual is drawn about 40 px long.
  const double magnification = largest > 0 ? std::max(1.0, NiceFloor(40 * unit / largest)) : 1.0;
  if (v.axes.size() == 3) {
    cv::arrowedLine(img, at(v.axes[0]), at(v.axes[1]), cv::Scalar(255, 140, 0), 2 * thick,
                    cv::LINE_AA, kShift, 0.1);
    cv::arrowedLine(img, at(v.axes[0]), at(v.axes[2]), cv::Scalar(255, 0, 255), 2 * thick,
                    cv::LINE_AA, kShift, 0.1);
    for (int i = 1; i <= 2; ++i) {
      cv::putText(img, i == 1 ? "x" : "y",
                  cv::Point(static_cast<int>(v.axes[static_cast<size_t>(i)].x() + 6 * unit),
                            static_cast<int>(v.axes[static_cast<size_t>(i)].y() + 6 * unit)),
                  cv::FONT_HERSHEY_SIMPLEX, 0.8 * unit,
                  i == 1 ? cv::Scalar(255, 140, 0) : cv::Scalar(255, 0, 255), 2 * thick,
                  cv::LINE_AA);
    }
  }
  for (size_t j = 0; j < v.measured.size(); ++j) {
    cv::circle(img, at(v.measured[j]), static_cast<int>(5 * unit * 16), cv::Scalar(0, 200, 0),
               thick, cv::LINE_AA, kShift);
  }
  for (size_t j = 0; j < v.predicted.size(); ++j) {
    const Eigen::Vector2d p = v.predicted[j];
    const double a = 3 * unit;
    cv::line(img, at(p - Eigen::Vector2d(a, a)), at(p + Eigen::Vector2d(a, a)),
             cv::Scalar(0, 0, 255), thick, cv::LINE_AA, kShift);
    cv::line(img, at(p - Eigen::Vector2d(a, -a)), at(p + Eigen::Vector2d(a, -a)),
             cv::Scalar(0, 0, 255), thick, cv::LINE_AA, kShift);
    if (j < n) {
      cv::line(img, at(p), at(p + magnification * (v.measured[j] - p)), cv::Scalar(0, 120, 255),
               2 * thick, cv::LINE_AA, kShift);
    }
  }
  DrawLegend(img, v, magnification, unit);
  return img;
}

// The calibration's numbers: parameters with their sigmas, the fit, the solver.
void AddCalibrationNumbers(const calib::CalibrationFile& file, Report& r) {
  const calib::Solution& s = file.solution;
  const calib::Intrinsics& k = s.calibration.intrinsics;
  const calib::Uncertainty& u = s.stddev;
  const bool sd = s.has_stddev;
  auto add = [&](std::string name, std::string value) {
    r.numbers.emplace_back(std::move(name), std::move(value));
  };
  add("created", Escape(file.created));
  add("method, model, kinematics",
      std::string(calib::ToString(s.method)) + ", " + std::string(calib::ToString(s.model)) + ", " +
          std::string(calib::ToString(s.calibration.kinematics.model)));
  add("k<sub>u</sub> (px)", WithSigma(k.ku, u.intrinsics[calib::kKu], 3, sd));
  add("k<sub>v</sub> (px)", WithSigma(k.kv, u.intrinsics[calib::kKv], 3, sd));
  add("u<sub>0</sub> (px)", WithSigma(k.u0, u.intrinsics[calib::kU0], 3, sd));
  add("v<sub>0</sub> (px)", WithSigma(k.v0, u.intrinsics[calib::kV0], 3, sd));
  const char* extra[] = {"", "", "", "", "skew", "k1", "k2", "p1", "p2", "k3"};
  const auto values = k.ToArray();
  for (int i : calib::FreeIntrinsics(s.model)) {
    if (i < calib::kSkewIdx) continue;
    const auto at = static_cast<size_t>(i);
    add(extra[i], WithSigma(values[at], u.intrinsics[at], 6, sd));
  }
  auto rigid = [&](const std::string& name, const calib::Rigid& T, const Eigen::Vector3d& sr,
                   const Eigen::Vector3d& st) {
    add(name + " rotation vector (deg)",
        Triple(calib::VectorFromRotation(T.R) * 180.0 / calib::kPi, sr, 4, sd));
    add(name + " translation (m)", Triple(T.t, st, 5, sd));
  };
  rigid("camera_from_robot", s.calibration.camera_from_robot, u.camera_from_robot_rotation_deg,
        u.camera_from_robot_translation_m);
  const bool scene = file.target == calib::CalibrationFile::Target::kScene;
  if (!scene) {
    rigid("camera_from_world (view 0)", s.calibration.camera_from_world,
          u.camera_from_world_rotation_deg, u.camera_from_world_translation_m);
  }
  if (s.calibration.kinematics.model == calib::KinematicsModel::kAxes) {
    add("tilt axis skew (deg)",
        WithSigma(calib::RadToDeg(s.calibration.kinematics.axis_skew_rad), u.axis_skew_deg, 4, sd));
    add("tilt axis offset (m)",
        WithSigma(s.calibration.kinematics.axis_offset_m, u.axis_offset_m, 5, sd));
  }
  add("RMS (px)", scene ? Fixed(s.report.rms_px, 4) + " (the inliers')"
                        : Fixed(s.report.rms_px, 4) + " (initial estimate " +
                              Fixed(s.report.initial_rms_px, 4) + ")");
  add("image noise (px, a coordinate)", Fixed(s.report.image_sigma_px, 4));
  add("solver", Escape(s.report.termination) + "; " + std::to_string(s.report.iterations) +
                    (s.method == calib::Method::kEa ? " generations" : " iterations") + ", " +
                    Fixed(s.report.solve_time_s, 3) + " s");
  if (file.predicted_stddev && sd) {
    // A planned run: the sigmas the plan predicted before the head moved,
    // beside those achieved.
    const calib::Uncertainty& p = *file.predicted_stddev;
    auto pair = [&](double predicted, double achieved, int digits) {
      return "predicted " + Fixed(predicted, digits) + ", achieved " + Fixed(achieved, digits);
    };
    for (const auto& [name, i] :
         {std::pair{"k<sub>u</sub>", calib::kKu}, std::pair{"k<sub>v</sub>", calib::kKv},
          std::pair{"u<sub>0</sub>", calib::kU0}, std::pair{"v<sub>0</sub>", calib::kV0}}) {
      const auto at = static_cast<size_t>(i);
      add(std::string("sigma of ") + name + " (px)", pair(p.intrinsics[at], u.intrinsics[at], 4));
    }
    add("sigma of the hand-eye translation (mm)",
        pair(1e3 * p.camera_from_robot_translation_m.norm(),
             1e3 * u.camera_from_robot_translation_m.norm(), 3));
  }
  if (!file.session.empty()) add("session", Escape(file.session));
  r.warnings = s.report.warnings;
}

// A calibration's verdict (its quality and the reasons), and its projection
// and pointing uncertainty maps.
void AddQualityAndMaps(const calib::CalibrationFile& file, Report& r) {
  const calib::Solution& s = file.solution;
  if (file.quality.is_object()) {
    // The verdict and its reasons (docs/calibration.md, "Quality").
    const std::string verdict = file.quality.value("verdict", "");
    std::string text = verdict;
    const nlohmann::json reasons = file.quality.value("reasons", nlohmann::json::array());
    for (size_t k = 0; k < reasons.size(); ++k) {
      if (reasons[k].is_string()) text += (k ? "; " : ": ") + reasons[k].get<std::string>();
    }
    if (const nlohmann::json& h = file.halves; h.is_object() && h.contains("factor")) {
      char halves[160];
      std::snprintf(halves, sizeof halves,
                    ". Its halves (the even and the odd views, solved apart): %s, factor %.2f",
                    h.value("verdict", "").c_str(), h.value("factor", 0.0));
      text += halves;
    }
    r.verdict = text;
    r.verdict_class = verdict == "good" ? "ok" : verdict == "usable" ? "usable" : "bad";
  }
  bool has_spans = false;
  const calib::QualityOptions o = calib::QualityOptionsOf(file.quality, &has_spans);
  r.uncertainty = calib::ProjectionUncertaintyMap(s, file.image_size, o.range_m);
  if (has_spans) {
    PointingMap p;
    p.map = calib::PointingUncertaintyMap(s, o);
    p.pan_deg = {o.pan_min_deg, o.pan_max_deg};
    p.tilt_deg = {o.tilt_min_deg, o.tilt_max_deg};
    for (const auto& a : s.pan_tilt) {
      if (a) p.views_deg.emplace_back(calib::RadToDeg(a->pan_rad), calib::RadToDeg(a->tilt_rad));
    }
    r.pointing = p;
  }
}

}  // namespace

Report CalibrationReport(const calib::CalibrationFile& file, const calib::Problem& problem,
                         const calib::Chart& chart, const std::vector<cv::Mat>& images) {
  const calib::Solution& s = file.solution;
  Report r;
  r.title = "Calibration of " + file.created;
  r.image_size = file.image_size;
  r.rms_px = s.report.rms_px;
  AddCalibrationNumbers(file, r);
  AddQualityAndMaps(file, r);
  // The poses as the solution used them (general ones corrected).
  calib::Problem used = problem;
  for (size_t k = 0; k < used.views.size() && k < s.base_from_robot.size(); ++k) {
    used.views[k].base_from_robot = s.base_from_robot[k];
  }
  const std::vector<Eigen::Vector3d> axes = AxisPoints(chart);
  for (size_t k = 0; k < used.views.size(); ++k) {
    const calib::View& v = used.views[k];
    const calib::Rigid T = calib::CameraFromWorld(s.calibration, used, k);
    ReportView rv;
    rv.image = k < images.size() ? images[k] : cv::Mat();
    rv.measured = v.image;
    rv.predicted = ProjectAll(s.calibration.intrinsics, T, v.world);
    rv.axes = ProjectAll(s.calibration.intrinsics, T, axes);
    rv.rms_px = k < s.report.per_view_rms_px.size() ? s.report.per_view_rms_px[k] : 0;
    rv.caption = "view " + std::to_string(k) + ": " + Angles(v.pan_tilt) + "; RMS " +
                 Fixed(rv.rms_px, 4) + " px, " + std::to_string(v.world.size()) + " points";
    r.views.push_back(std::move(rv));
  }
  return r;
}

Report VerificationReport(const calib::Verification& verification,
                          const calib::CalibrationFile& file,
                          const std::vector<calib::VerifyView>& views, const calib::Chart& chart,
                          const std::vector<cv::Mat>& images) {
  Report r;
  r.title = "Verification of the calibration of " + file.created;
  r.image_size = file.image_size;
  r.rms_px = verification.rms_px;
  r.verdict_ok = verification.ok;
  r.verdict = verification.ok
                  ? "ok: factor " + Fixed(verification.factor, 2) + ", at most " +
                        Fixed(verification.tolerance, 2)
                  : "worse than expected: factor " + Fixed(verification.factor, 2) + ", above " +
                        Fixed(verification.tolerance, 2) +
                        ". The camera may have moved on its mount, or the model does not fit the "
                        "head: calibrate again.";
  r.numbers = {{"RMS (px)", Fixed(verification.rms_px, 4)},
               {"expected RMS (px)", Fixed(verification.expected_rms_px, 4)},
               {"factor (whitened RMS)", Fixed(verification.factor, 3)},
               {"RMS / expected", Fixed(verification.rms_ratio, 3)},
               {"image noise (px, a coordinate)", Fixed(verification.image_sigma_px, 4)},
               {"calibration", Escape(file.created)}};
  const calib::PointingModel model = calib::PointingModelOf(file.solution);
  const calib::Calibration& c = model.calibration;
  const calib::Rigid base_from_world = calib::BaseFromWorld(model, c);
  const std::vector<Eigen::Vector3d> axes = AxisPoints(chart);
  for (size_t k = 0; k < views.size() && k < verification.views.size(); ++k) {
    const calib::ViewCheck& check = verification.views[k];
    const calib::Rigid T = calib::BaseFromCamera(c, views[k].at).Inverse() * base_from_world;
    ReportView rv;
    rv.image = k < images.size() ? images[k] : cv::Mat();
    rv.measured = views[k].measured;
    rv.predicted = check.predicted;
    rv.axes = ProjectAll(c.intrinsics, T, axes);
    rv.rms_px = check.rms_px;
    rv.expected_rms_px = check.expected_rms_px;
    rv.caption = "view " + std::to_string(k) + ": " + Angles(views[k].at) + "; RMS " +
                 Fixed(check.rms_px, 4) + " px, expected " + Fixed(check.expected_rms_px, 4) +
                 " px, max " + Fixed(check.max_px, 3) + " px";
    r.views.push_back(std::move(rv));
  }
  return r;
}

Report SceneCalibrationReport(const calib::CalibrationFile& file,
                              const std::vector<calib::PanTilt>& angles,
                              const std::vector<std::vector<Eigen::Vector2d>>& features,
                              const std::vector<cv::Mat>& images) {
  Report r;
  r.title = "Calibration on the scene of " + file.created;
  r.image_size = file.image_size;
  r.rms_px = file.solution.report.rms_px;
  AddCalibrationNumbers(file, r);
  const nlohmann::json& scene = file.scene;
  auto number = [&](const char* key) {
    const nlohmann::json v = scene.value(key, nlohmann::json());
    return v.is_number() ? v.get<double>() : 0.0;
  };
  r.numbers.emplace_back("views, tracks, points",
                         std::to_string(static_cast<int>(number("views"))) + ", " +
                             std::to_string(static_cast<int>(number("tracks"))) + ", " +
                             std::to_string(static_cast<int>(number("points"))));
  r.numbers.emplace_back(
      "features a view (the fewest)",
      Fixed(number("features_per_view"), 0) + " (" + Fixed(number("fewest_features"), 0) + ")");
  r.numbers.emplace_back("inliers, distinct matches",
                         Fixed(100 * number("inlier_share"), 1) + "%, " +
                             Fixed(100 * number("distinct_share"), 1) + "%");
  if (scene.contains("moved_share")) {
    r.numbers.emplace_back("moved at the start (its features gone at the return)",
                           Fixed(100 * number("moved_share"), 1) + "%");
  }
  r.numbers.emplace_back(
      "the offset's length (m), held",
      Fixed(number("offset_m"), 4) + ", from " + Escape(scene.value("offset_from", "")));
  AddQualityAndMaps(file, r);
  for (size_t k = 0; k < angles.size(); ++k) {
    ReportView rv;
    rv.image = k < images.size() ? images[k] : cv::Mat();
    if (k < features.size()) rv.measured = rv.predicted = features[k];
    rv.caption = "view " + std::to_string(k) + ": " + Angles(angles[k]) + "; " +
                 std::to_string(rv.measured.size()) + " features";
    r.views.push_back(std::move(rv));
  }
  return r;
}

Report SceneCheckReport(const calib::SceneCheck& check, const calib::CalibrationFile& file,
                        const std::vector<calib::SceneCheckPose>& poses,
                        const std::vector<cv::Mat>& images,
                        const std::vector<std::pair<std::string, std::string>>& history) {
  Report r;
  r.title = "Check on the scene of the calibration of " + file.created;
  r.image_size = file.image_size;
  r.rms_px = check.rms_px;
  r.verdict_ok = check.ok;
  const std::string factors =
      "factor " + Fixed(check.factor, 2) + ", change factor " + Fixed(check.change_factor, 2);
  r.verdict = check.ok ? "ok: " + factors + ", at most " + Fixed(check.tolerance, 2)
                       : "changed: " + factors + ", above " + Fixed(check.tolerance, 2) +
                             ". The camera turned on its mount or the lens was refocused: "
                             "calibrate again.";
  const calib::SceneChangeVector& d = check.change;
  const calib::SceneChangeVector& sd = check.sigma;
  r.numbers = {
      {"factor (nothing changed)", Fixed(check.factor, 3)},
      {"change factor", Fixed(check.change_factor, 3)},
      {"noise of a difference (px, a coordinate)", Fixed(check.sigma_px, 4)},
      {"change of k<sub>u</sub> (px)", WithSigma(d(0), sd(0), 3, true)},
      {"change of k<sub>v</sub> (px)", WithSigma(d(1), sd(1), 3, true)},
      {"change of u<sub>0</sub> (px)", WithSigma(d(2), sd(2), 3, true)},
      {"change of v<sub>0</sub> (px)", WithSigma(d(3), sd(3), 3, true)},
      {"the camera's turn about its x, y, z (deg)",
       Triple(d.tail<3>() * 180.0 / calib::kPi, sd.tail<3>() * 180.0 / calib::kPi, 4, true)},
      {"calibration", Escape(file.created)}};
  for (const auto& [session, what] : history) {
    r.numbers.emplace_back("check " + Escape(session), Escape(what));
  }
  for (size_t k = 0; k < poses.size(); ++k) {
    ReportView rv;
    rv.image = k < images.size() ? images[k] : cv::Mat();
    rv.measured = poses[k].now;
    rv.predicted = poses[k].reference;  // where the reference saw them
    double ss = 0;
    for (size_t j = 0; j < rv.measured.size(); ++j) {
      ss += (rv.measured[j] - rv.predicted[j]).squaredNorm();
    }
    rv.rms_px = rv.measured.empty() ? 0 : std::sqrt(ss / static_cast<double>(rv.measured.size()));
    const int inliers = k < check.inliers.size() ? check.inliers[k] : 0;
    rv.caption = "pose " + std::to_string(k) + ": " + Angles(poses[k].at) + "; " +
                 std::to_string(rv.measured.size()) + " features found again, " +
                 std::to_string(inliers) + " fit; moved " + Fixed(rv.rms_px, 3) +
                 " px RMS from where the reference saw them";
    r.views.push_back(std::move(rv));
  }
  return r;
}

Result<std::vector<cv::Mat>> SessionImages(const calib::Session& session, const fs::path& folder) {
  std::vector<cv::Mat> out;
  for (const calib::SessionView& v : session.views) {
    if (v.image.empty()) {
      out.emplace_back();
      continue;
    }
    auto read = image::ReadImage(folder / v.image, calib::kMaxImagePixels);
    if (!read) return read.error();
    out.push_back(*read);
  }
  return out;
}

namespace {

using WriteFile = std::function<Status(const std::string& name, const std::string& contents)>;

// The views drawn and encoded a few at a time, each on its own thread
// (some 80 ms each for a 1280x960 picture: the report is written at the
// end of a run, after the head's last view), written as view-K.png; their
// <figure> elements.
Result<std::string> WriteViews(const Report& report, const WriteFile& write) {
  const size_t views = report.views.size();
  const size_t window = std::max<size_t>(2, std::thread::hardware_concurrency());
  std::vector<std::future<Result<std::string>>> pngs(views);
  auto draw = [&](size_t k) {
    pngs[k] = std::async(std::launch::async, [&view = report.views[k], size = report.image_size] {
      return image::EncodePng(Annotate(view, size));
    });
  };
  for (size_t k = 0; k < std::min(window, views); ++k) draw(k);
  std::string figures;
  for (size_t k = 0; k < views; ++k) {
    const std::string name = "view-" + std::to_string(k) + ".png";
    auto png = pngs[k].get();
    if (k + window < views) draw(k + window);
    if (!png) return png.error().With("drawing " + name);
    if (Status s = write(name, *png); !s) return s.error();
    figures += "<figure><a href=\"" + name + "\"><img src=\"" + name + "\" alt=\"" +
               Escape(report.views[k].caption) + "\"></a><figcaption>" +
               Escape(report.views[k].caption) + "</figcaption></figure>\n";
  }
  return figures;
}

// The page's head, its title, the verdict, the numbers and the warnings.
std::string PageTop(const Report& report) {
  std::string html =
      "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>" +
      Escape(report.title) +
      "</title>\n<style>\n"
      "body{font-family:sans-serif;margin:2em;max-width:1400px;color:#222}\n"
      "table{border-collapse:collapse}td,th{padding:3px 12px;border-bottom:1px solid #ddd;"
      "text-align:left}\n"
      ".ok{background:#e3f4e3;border-left:6px solid #2a2}.bad{background:#fbe3e3;"
      "border-left:6px solid #c22}.usable{background:#fdf3d8;border-left:6px solid #d90}"
      ".verdict{padding:8px 14px;font-size:1.2em}\n"
      ".warn{color:#a40}.charts img{max-width:48%;margin-right:1%}\n"
      ".views{display:grid;grid-template-columns:repeat(auto-fill,minmax(560px,1fr));gap:16px}\n"
      "figure{margin:0}figure img{width:100%}figcaption{font-size:0.9em}\n"
      "</style>\n</head>\n<body>\n<h1>" +
      Escape(report.title) + "</h1>\n";
  if (report.verdict) {
    const std::string style = !report.verdict_class.empty() ? report.verdict_class
                              : report.verdict_ok           ? "ok"
                                                            : "bad";
    html += "<p class=\"verdict " + style + "\">" + Escape(*report.verdict) + "</p>\n";
  }
  html += "<table>\n";
  for (const auto& [name, value] : report.numbers) {
    html += "<tr><th>" + name + "</th><td>" + value + "</td></tr>\n";
  }
  html += "</table>\n";
  if (!report.warnings.empty()) {
    html += "<h2>Warnings</h2>\n<ul class=\"warn\">\n";
    for (const std::string& w : report.warnings) html += "<li>" + Escape(w) + "</li>\n";
    html += "</ul>\n";
  }
  return html;
}

// The maps' section (uncertainty.svg, and pointing.svg with `pointing`).
std::string MapsSection(bool pointing) {
  return "<h2>Uncertainty</h2>\n<p>How far from where this calibration puts it a point fixed to "
         "the head's base may be imaged (one sigma, from the calibration's covariance), over the "
         "image; the white dots are the corners the views measured, so the map shows where the "
         "views left the image uncovered. Beside it, how far off the head may point at a point "
         "at that range, over the unit's pan and tilt range, with the views' angles.</p>\n<div "
         "class=\"charts\"><img src=\"uncertainty.svg\" alt=\"the projection uncertainty over "
         "the image\">" +
         std::string(pointing ? "<img src=\"pointing.svg\" alt=\"the pointing uncertainty over "
                                "the pan-tilt range\">"
                              : "") +
         "</div>\n";
}

}  // namespace

Result<fs::path> Write(const Report& report, const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) return MakeError(ErrorCode::kIo, "cannot create " + dir.string() + ": " + ec.message());
  const WriteFile write = [&](const std::string& name, const std::string& contents) {
    return pthead::WriteFileAtomically(dir / name, contents);
  };
  auto figures = WriteViews(report, write);
  if (!figures) return figures.error();
  const std::string map = UncertaintyMapSvg(report), pointing = PointingMapSvg(report);
  for (const auto& [name, svg] :
       {std::pair{"residuals.svg", ResidualScatterSvg(report)},
        std::pair{"rms.svg", RmsBarsSvg(report)}, std::pair{"uncertainty.svg", map},
        std::pair{"pointing.svg", pointing}}) {
    if (svg.empty()) continue;
    if (Status s = write(name, svg); !s) return s.error();
  }
  std::string html = PageTop(report);
  if (!map.empty()) html += MapsSection(!pointing.empty());
  html +=
      "<h2>Residuals</h2>\n<div class=\"charts\"><img src=\"residuals.svg\" alt=\"every "
      "residual\"><img src=\"rms.svg\" alt=\"each view's RMS\"></div>\n"
      "<h2>Views</h2>\n<p>Green rings: the corners found. Red crosses: where the model puts "
      "them. Orange: each residual, magnified as each image says. Blue and magenta: the "
      "chart's x and y axes.</p>\n<div class=\"views\">\n" +
      *figures + "</div>\n</body>\n</html>\n";
  if (Status s = write("index.html", html); !s) return s.error();
  return dir / "index.html";
}

}  // namespace pthead::report
