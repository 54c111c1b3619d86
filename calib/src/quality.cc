#include "pthead/calib/quality.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "pthead/calib/pointing.h"
#include "pthead/calib/rigid.h"

namespace pthead::calib {

namespace {

// The one-sigma radial error (px) with which a point fixed to the base,
// seen from `angles` at camera-frame point `x_camera` by the nominal
// calibration, is imaged: sqrt(trace(J C J^T)), J by central differences
// along the covariance (pointing.h).
double ProjectionSigmaPx(const PointingModel& model, const std::vector<Moved>& moved,
                         const PanTilt& angles, const Eigen::Vector3d& x_camera) {
  const Eigen::Vector3d base_point = BaseFromCamera(model.calibration, angles) * x_camera;
  auto pixel = [&](const Calibration& c) {
    return Project(c.intrinsics, BaseFromCamera(c, angles).Inverse() * base_point);
  };
  const auto n = static_cast<Eigen::Index>(moved.size());
  Eigen::MatrixXd J(2, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Moved& m = moved[static_cast<size_t>(i)];
    J.col(i) = (pixel(m.plus) - pixel(m.minus)) / m.step;
  }
  return std::sqrt(std::max((J * model.covariance.matrix * J.transpose()).trace(), 0.0));
}

std::string Number(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g", v);
  return text;
}

}  // namespace

Quality AssessQuality(const Solution& solution, ImageSize size, const QualityOptions& o) {
  Quality q;
  q.range_m = o.range_m;
  q.pan_min_deg = o.pan_min_deg;
  q.pan_max_deg = o.pan_max_deg;
  q.tilt_min_deg = o.tilt_min_deg;
  q.tilt_max_deg = o.tilt_max_deg;
  const Calibration& c = solution.calibration;
  q.chart_distance_m = c.camera_from_world.t.norm();
  const PointingModel model = PointingModelOf(solution);
  const bool sigmas = solution.has_stddev && !model.covariance.empty();
  if (sigmas) {
    const std::vector<Moved> moved = MovedAlongTheCovariance(model);
    const double w = size.width, h = size.height;
    const Eigen::Vector2d pixels[5] = {{0.5 * w, 0.5 * h}, {0, 0}, {w, 0}, {0, h}, {w, h}};
    const PanTilt straight{0, 0};
    for (size_t k = 0; k < 5; ++k) {
      const Eigen::Vector2d xy = Unproject(c.intrinsics, pixels[k]);
      const Eigen::Vector3d ray(xy.x(), xy.y(), 1.0);
      if (q.chart_distance_m > 0) {  // none for a scene's calibration
        q.at_chart_px[k] = ProjectionSigmaPx(model, moved, straight, q.chart_distance_m * ray);
      }
      q.at_range_px[k] = ProjectionSigmaPx(model, moved, straight, o.range_m * ray);
    }
    // Pointing: a point on the optical axis at range_m, imaged at (u0, v0)
    // when aimed at, anywhere over the range (a 5 x 5 grid).
    const UncertaintyMap pointing = PointingUncertaintyMap(solution, o, 5, 5);
    q.pointing_deg = *std::max_element(pointing.sigma.begin(), pointing.sigma.end());
  }
  // Estimated parameters the views did not determine: skew and distortion.
  static const char* kNames[] = {"ku", "kv", "u0", "v0", "skew", "k1", "k2", "p1", "p2", "k3"};
  const auto values = c.intrinsics.ToArray();
  for (int i : FreeIntrinsics(solution.model)) {
    if (i < kSkewIdx || !sigmas) continue;
    const double v = values[static_cast<size_t>(i)];
    const double s = solution.stddev.intrinsics[static_cast<size_t>(i)];
    if (s > std::abs(v))
      q.undetermined.push_back(std::string(kNames[i]) + " " + Number(v) + " +- " + Number(s));
  }

  // The verdict: the worst of the reasons.
  int level = 0;  // 0 good, 1 usable, 2 poor
  auto reason = [&](int at, const std::string& why) {
    level = std::max(level, at);
    q.reasons.push_back(why);
  };
  if (!sigmas)
    reason(2, "no sigmas (a singular covariance): the views do not determine the calibration");
  if (solution.report.misfit) {
    reason(2,
           "the model does not fit the views (the warnings say how): its errors are larger than "
           "its sigmas say");
  }
  for (const std::string& u : q.undetermined) {
    reason(2, u + ": not determined by these views; use planned views or fewer distortion terms");
  }
  if (sigmas) {
    const double corner = *std::max_element(q.at_range_px.begin() + 1, q.at_range_px.end());
    const std::string projection = "a point at " + Number(o.range_m) + " m is imaged within " +
                                   Number(corner) + " px (one sigma) at the image's corners";
    if (corner > o.poor_px) {
      reason(2, projection + ", more than " + Number(o.poor_px) + " px");
    } else if (corner > o.good_px) {
      reason(1, projection + ", more than " + Number(o.good_px) + " px");
    }
    const std::string pointing =
        "the head points within " + Number(q.pointing_deg) + " deg (one sigma) over its range";
    if (q.pointing_deg > o.poor_deg) {
      reason(2, pointing + ", more than " + Number(o.poor_deg) + " deg");
    } else if (q.pointing_deg > o.good_deg) {
      reason(1, pointing + ", more than " + Number(o.good_deg) + " deg");
    }
    if (level == 0) reason(0, projection + ", and " + pointing);
  }
  static const char* kVerdicts[] = {"good", "usable", "poor"};
  q.verdict = kVerdicts[level];
  return q;
}

std::vector<Eigen::Vector2d> CellCentres(ImageSize size, int cols, int rows) {
  std::vector<Eigen::Vector2d> out;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      out.emplace_back((c + 0.5) * size.width / cols, (r + 0.5) * size.height / rows);
    }
  }
  return out;
}

std::vector<PanTilt> PanTiltGrid(const QualityOptions& o, int cols, int rows) {
  std::vector<PanTilt> out;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const double pan =
          o.pan_min_deg + (o.pan_max_deg - o.pan_min_deg) * c / std::max(1, cols - 1);
      const double tilt =
          o.tilt_max_deg - (o.tilt_max_deg - o.tilt_min_deg) * r / std::max(1, rows - 1);
      out.push_back({DegToRad(pan), DegToRad(tilt)});
    }
  }
  return out;
}

UncertaintyMap ProjectionUncertaintyMap(const Solution& solution, ImageSize size, double range_m,
                                        int cols, int rows) {
  UncertaintyMap map{cols, rows, range_m, {}};
  const PointingModel model = PointingModelOf(solution);
  if (!solution.has_stddev || model.covariance.empty()) return map;
  const std::vector<Moved> moved = MovedAlongTheCovariance(model);
  const Intrinsics& k = solution.calibration.intrinsics;
  for (const Eigen::Vector2d& pixel : CellCentres(size, cols, rows)) {
    const Eigen::Vector2d xy = Unproject(k, pixel);
    map.sigma.push_back(ProjectionSigmaPx(model, moved, PanTilt{0, 0},
                                          range_m * Eigen::Vector3d(xy.x(), xy.y(), 1.0)));
  }
  return map;
}

UncertaintyMap PointingUncertaintyMap(const Solution& solution, const QualityOptions& o, int cols,
                                      int rows) {
  UncertaintyMap map{cols, rows, o.range_m, {}};
  const PointingModel model = PointingModelOf(solution);
  if (!solution.has_stddev || model.covariance.empty()) return map;
  const std::vector<Moved> moved = MovedAlongTheCovariance(model);
  const double ku = solution.calibration.intrinsics.ku;
  for (const PanTilt& at : PanTiltGrid(o, cols, rows)) {
    const double px = ProjectionSigmaPx(model, moved, at, Eigen::Vector3d(0, 0, o.range_m));
    map.sigma.push_back(RadToDeg(std::atan(px / ku)));
  }
  return map;
}

nlohmann::json ToJson(const Quality& q) {
  auto five = [](const std::array<double, 5>& a) {
    return nlohmann::json{{"centre", a[0]}, {"corners", {a[1], a[2], a[3], a[4]}}};
  };
  nlohmann::json j = {{"verdict", q.verdict},
                      {"reasons", q.reasons},
                      {"range_m", q.range_m},
                      {"projection_px_at_range", five(q.at_range_px)},
                      {"pointing_deg", q.pointing_deg},
                      {"pan_deg", {q.pan_min_deg, q.pan_max_deg}},
                      {"tilt_deg", {q.tilt_min_deg, q.tilt_max_deg}},
                      {"undetermined", q.undetermined}};
  if (q.chart_distance_m > 0) {  // a chart's calibration
    j["chart_distance_m"] = q.chart_distance_m;
    j["projection_px_at_chart"] = five(q.at_chart_px);
  }
  return j;
}

QualityOptions QualityOptionsOf(const nlohmann::json& q, bool* has_spans) {
  QualityOptions o;
  if (has_spans) *has_spans = false;
  if (!q.is_object()) return o;
  if (const auto it = q.find("range_m");
      it != q.end() && it->is_number() && it->get<double>() > 0) {
    o.range_m = *it;
  }
  auto span = [&](const char* key, double& lo, double& hi) {
    const auto it = q.find(key);
    if (it == q.end() || !it->is_array() || it->size() != 2) return false;
    if (!(*it)[0].is_number() || !(*it)[1].is_number()) return false;
    const double a = (*it)[0], b = (*it)[1];
    if (!(a < b)) return false;
    lo = a;
    hi = b;
    return true;
  };
  const bool pan = span("pan_deg", o.pan_min_deg, o.pan_max_deg);
  const bool tilt = span("tilt_deg", o.tilt_min_deg, o.tilt_max_deg);
  if (has_spans) *has_spans = pan && tilt;
  return o;
}

}  // namespace pthead::calib
