#include "pthead/calib/verify.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "pthead/calib/camera_model.h"

namespace pthead::calib {

Result<std::vector<PanTilt>> PlanVerifyPoses(const PointingModel& model, const Chart& chart,
                                             ImageSize image_size, const PanTiltRange& range,
                                             const std::vector<PanTilt>& used,
                                             const PlanOptions& options) {
  if (options.views < 1) return MakeError(ErrorCode::kInvalidArgument, "plan at least one view");
  auto seeing = PosesSeeingTheChart(model, chart, image_size, range, options.constraints);
  if (!seeing) return seeing.error();
  std::vector<PanTilt> candidates;
  for (const PanTilt& at : *seeing) {
    bool near_used = false;
    for (const PanTilt& u : used) near_used |= DistanceDeg(at, u) < options.min_separation_deg;
    if (!near_used) candidates.push_back(at);
  }
  if (static_cast<int>(candidates.size()) < options.views) {
    const std::string found =
        (candidates.empty() ? std::string("no pose")
                            : "only " + std::to_string(candidates.size()) + " poses") +
        " within the limits keep the whole chart in view, away from the calibration's own views";
    if (static_cast<int>(candidates.size()) < kMinVerifyViews) {
      return MakeError(ErrorCode::kNotFound, found + ", and a verification needs " +
                                                 std::to_string(kMinVerifyViews) +
                                                 ": widen the limits or move the chart");
    }
    return MakeError(
        ErrorCode::kNotFound,
        found + "; ask for " + std::to_string(candidates.size()) + " or fewer, or move the chart");
  }
  // Farthest-point sampling: each pose the farthest from all chosen so far
  // (the calibration's views among them, when there are any).
  std::vector<double> nearest(candidates.size(), std::numeric_limits<double>::infinity());
  auto chose = [&](const PanTilt& p) {
    for (size_t i = 0; i < candidates.size(); ++i) {
      nearest[i] = std::min(nearest[i], DistanceDeg(candidates[i], p));
    }
  };
  for (const PanTilt& u : used) chose(u);
  std::vector<PanTilt> out;
  if (used.empty()) {
    // Start at the pose nearest the middle of those that see the chart.
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const PanTilt& p : candidates) mean += Eigen::Vector2d(p.pan_rad, p.tilt_rad);
    mean /= static_cast<double>(candidates.size());
    const PanTilt middle{mean.x(), mean.y()};
    const auto first = std::min_element(candidates.begin(), candidates.end(),
                                        [&](const PanTilt& a, const PanTilt& b) {
                                          return DistanceDeg(a, middle) < DistanceDeg(b, middle);
                                        });
    out.push_back(*first);
    chose(*first);
  }
  while (static_cast<int>(out.size()) < options.views) {
    const auto far = std::max_element(nearest.begin(), nearest.end());
    const PanTilt p = candidates[static_cast<size_t>(far - nearest.begin())];
    out.push_back(p);
    chose(p);
  }
  return out;
}

Result<Verification> Verify(const PointingModel& model, double image_sigma_px,
                            const std::vector<VerifyView>& views, double tolerance) {
  if (views.empty()) return MakeError(ErrorCode::kInvalidArgument, "there are no views to verify");
  if (!(image_sigma_px > 0) || !(tolerance > 0)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the image noise and the tolerance must be positive");
  }
  Verification out;
  out.image_sigma_px = image_sigma_px;
  out.tolerance = tolerance;
  const double noise = 2 * image_sigma_px * image_sigma_px;  // E|r|^2 of a point from the image
  double sum = 0, expected = 0;
  size_t count = 0;
  std::vector<double> r;             // every residual, u and v
  std::vector<Eigen::MatrixXd> jac;  // and its rows of the Jacobian, by point
  for (size_t k = 0; k < views.size(); ++k) {
    const VerifyView& v = views[k];
    if (v.world.empty() || v.world.size() != v.measured.size()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "view " + std::to_string(k) + " has " + std::to_string(v.measured.size()) +
                           " points found for " + std::to_string(v.world.size()) + " chart points");
    }
    ViewCheck check;
    check.at = v.at;
    double view_sum = 0, view_variance = 0;
    for (size_t j = 0; j < v.world.size(); ++j) {
      Target target;
      target.world = v.world[j];
      auto p = Predict(model, target, v.at, v.at);
      if (!p) return p.error().With("predicting view " + std::to_string(k));
      check.predicted.push_back(p->pixel);
      const Eigen::Vector2d d = v.measured[j] - p->pixel;
      r.push_back(d.x());
      r.push_back(d.y());
      if (p->jacobian.size() > 0) jac.push_back(p->jacobian);
      const double r2 = d.squaredNorm();
      view_sum += r2;
      check.max_px = std::max(check.max_px, std::sqrt(r2));
      // No covariance: the image noise alone.
      if (std::isfinite(p->error_px)) view_variance += p->error_px * p->error_px;
    }
    const auto n = static_cast<double>(v.world.size());
    check.rms_px = std::sqrt(view_sum / n);
    check.calibration_px = std::sqrt(view_variance / n);
    check.expected_rms_px = std::sqrt(noise + view_variance / n);
    sum += view_sum;
    expected += noise * n + view_variance;
    count += v.world.size();
    out.views.push_back(std::move(check));
  }
  out.rms_px = std::sqrt(sum / static_cast<double>(count));
  out.expected_rms_px = std::sqrt(expected / static_cast<double>(count));
  out.rms_ratio = out.expected_rms_px > 0 ? out.rms_px / out.expected_rms_px
                                          : std::numeric_limits<double>::infinity();
  // The whitened RMS: r' S^-1 r over the residuals' count, S = s2 I + J C J'
  // their covariance. With C = L L', B = J L: S^-1 = (I - B (s2 I + B'B)^-1 B') / s2.
  const double s2 = image_sigma_px * image_sigma_px;
  const Eigen::Map<const Eigen::VectorXd> res(r.data(), static_cast<Eigen::Index>(r.size()));
  double chi2 = res.squaredNorm() / s2;
  if (!jac.empty() && jac.size() * 2 == r.size()) {
    const Eigen::MatrixXd& C = model.covariance.matrix;
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(C);
    const Eigen::MatrixXd L =
        eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
    Eigen::MatrixXd B(res.size(), C.cols());
    for (size_t i = 0; i < jac.size(); ++i) {
      B.middleRows(static_cast<Eigen::Index>(2 * i), 2) = jac[i] * L;
    }
    const Eigen::VectorXd Btr = B.transpose() * res;
    const Eigen::MatrixXd inner =
        s2 * Eigen::MatrixXd::Identity(C.cols(), C.cols()) + B.transpose() * B;
    chi2 = (res.squaredNorm() - Btr.dot(inner.ldlt().solve(Btr))) / s2;
  }
  out.factor = std::sqrt(std::max(chi2, 0.0) / static_cast<double>(res.size()));
  out.ok = out.factor <= tolerance;
  return out;
}

nlohmann::json ToJson(const Verification& v) {
  nlohmann::json views = nlohmann::json::array();
  for (const ViewCheck& c : v.views) {
    views.push_back({{"pan_deg", RadToDeg(c.at.pan_rad)},
                     {"tilt_deg", RadToDeg(c.at.tilt_rad)},
                     {"points", c.predicted.size()},
                     {"rms_px", c.rms_px},
                     {"max_px", c.max_px},
                     {"expected_rms_px", c.expected_rms_px},
                     {"calibration_px", c.calibration_px}});
  }
  return {{"verdict", v.ok ? "ok" : "worse_than_expected"},
          {"factor", v.factor},
          {"tolerance", v.tolerance},
          {"rms_px", v.rms_px},
          {"expected_rms_px", v.expected_rms_px},
          {"rms_ratio",
           std::isfinite(v.rms_ratio) ? nlohmann::json(v.rms_ratio) : nlohmann::json(nullptr)},
          {"image_sigma_px", v.image_sigma_px},
          {"views", views}};
}

}  // namespace pthead::calib
