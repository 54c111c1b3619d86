#include "pthead/calib/scene_check.h"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <string>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/pointing.h"
#include "pthead/calib/rigid.h"

namespace pthead::calib {
namespace {

constexpr int kPoseSize = 2;  // dpan, dtilt

struct PoseData {
  Eigen::Vector3d pan_axis, tilt_axis;  // in the camera frame, at the pose
  std::vector<Eigen::Vector3d> rays;    // Unproject(K, reference), z = 1
  std::vector<Eigen::Vector2d> now;
  std::vector<bool> inlier;
};

// The axis w of camera_from_base's rotation as one angle of `angles`
// grows: R(angles + eps) = Exp([w] eps) R(angles).
Eigen::Vector3d AxisInCamera(const Calibration& calibration, const PanTilt& angles, bool pan) {
  constexpr double kEps = 1e-6;
  PanTilt moved = angles;
  (pan ? moved.pan_rad : moved.tilt_rad) += kEps;
  const Eigen::Matrix3d r0 = BaseFromCamera(calibration, angles).Inverse().R;
  const Eigen::Matrix3d r1 = BaseFromCamera(calibration, moved).Inverse().R;
  return VectorFromRotation(r1 * r0.transpose()) / kEps;
}

// The feature's pixel with the change `c` and the pose's error `e`.
Eigen::Vector2d Predicted(const Intrinsics& k0, const PoseData& p, const Eigen::Vector3d& ray,
                          const double* c, const double* e) {
  Intrinsics k = k0;
  k.ku += c[0];
  k.kv += c[1];
  k.u0 += c[2];
  k.v0 += c[3];
  const Eigen::Matrix3d dr = RotationFromVector(Eigen::Vector3d(c[4], c[5], c[6]));
  const Eigen::Matrix3d ei = RotationFromVector(e[0] * p.pan_axis + e[1] * p.tilt_axis);
  return Project(k, dr * ei * ray);
}

class ChangeFit {
 public:
  ChangeFit(const Calibration& calibration, std::vector<PoseData>& poses,
            const SceneCheckOptions& o)
      : k0_(calibration.intrinsics),
        poses_(poses),
        options_(o),
        n_(kSceneChangeSize + kPoseSize * static_cast<int>(poses.size())),
        x_(Eigen::VectorXd::Zero(n_)) {}

  // Gauss-Newton on the inliers, the change free or held at zero; the
  // normal matrix of the last step kept.
  void Solve(double sigma_px, bool change_free) {
    if (!change_free) x_.head<kSceneChangeSize>().setZero();
    for (int iteration = 0; iteration < 3; ++iteration) {
      Normal(sigma_px);
      Eigen::VectorXd step = Eigen::VectorXd::Zero(n_);
      if (change_free) {
        step = h_.ldlt().solve(-g_);
      } else {
        const int m = n_ - kSceneChangeSize;
        step.tail(m) = h_.bottomRightCorner(m, m).ldlt().solve(-g_.tail(m));
      }
      x_ += step;
    }
    Normal(sigma_px);
  }

  // Chi-square of the inliers' residuals and the poses' prior.
  double Cost(double sigma_px) const {
    double cost = 0;
    ForEachInlier([&](int, const PoseData&, const Eigen::Vector3d&, const Eigen::Vector2d& r) {
      cost += r.squaredNorm() / (sigma_px * sigma_px);
    });
    const double prior = options_.repeat_sigma_rad;
    cost += x_.tail(n_ - kSceneChangeSize).squaredNorm() / (prior * prior);
    return cost;
  }

  // Every match's residual, and the inliers' count of coordinates.
  std::vector<Eigen::Vector2d> Residuals(size_t pose) const {
    std::vector<Eigen::Vector2d> out;
    const PoseData& p = poses_[pose];
    for (size_t j = 0; j < p.rays.size(); ++j) {
      out.push_back(Predicted(k0_, p, p.rays[j], x_.data(), PoseParams(pose)) - p.now[j]);
    }
    return out;
  }

  [[nodiscard]] const Eigen::VectorXd& x() const { return x_; }
  [[nodiscard]] const Eigen::MatrixXd& normal() const { return h_; }

 private:
  const double* PoseParams(size_t pose) const {
    return x_.data() + kSceneChangeSize + kPoseSize * pose;
  }

  template <typename F>
  void ForEachInlier(const F& f) const {
    for (size_t i = 0; i < poses_.size(); ++i) {
      const PoseData& p = poses_[i];
      for (size_t j = 0; j < p.rays.size(); ++j) {
        if (!p.inlier[j]) continue;
        f(static_cast<int>(i), p, p.rays[j],
          Predicted(k0_, p, p.rays[j], x_.data(), PoseParams(i)) - p.now[j]);
      }
    }
  }

  // The normal equations at x_: h = J'J / sigma^2 + prior, g = J'r / sigma^2
  // + prior x; J by central differences over the 9 parameters a match has.
  void Normal(double sigma_px) {
    h_ = Eigen::MatrixXd::Zero(n_, n_);
    g_ = Eigen::VectorXd::Zero(n_);
    constexpr int kLocal = kSceneChangeSize + kPoseSize;
    const double w = 1 / (sigma_px * sigma_px);
    ForEachInlier(
        [&](int i, const PoseData& p, const Eigen::Vector3d& ray, const Eigen::Vector2d& r) {
          double local[kLocal];
          std::copy_n(x_.data(), kSceneChangeSize, local);
          std::copy_n(PoseParams(static_cast<size_t>(i)), kPoseSize, local + kSceneChangeSize);
          Eigen::Matrix<double, 2, kLocal> j;
          for (int c = 0; c < kLocal; ++c) {
            const double h = c < 4 ? 1e-3 : 1e-7;  // px, rad
            const double keep = local[c];
            local[c] = keep + h;
            const Eigen::Vector2d plus = Predicted(k0_, p, ray, local, local + kSceneChangeSize);
            local[c] = keep - h;
            const Eigen::Vector2d minus = Predicted(k0_, p, ray, local, local + kSceneChangeSize);
            local[c] = keep;
            j.col(c) = (plus - minus) / (2 * h);
          }
          int index[kLocal];
          for (int c = 0; c < kLocal; ++c) {
            index[c] =
                c < kSceneChangeSize ? c : kSceneChangeSize + kPoseSize * i + c - kSceneChangeSize;
          }
          const Eigen::Matrix<double, kLocal, kLocal> jtj = j.transpose() * j;
          const Eigen::Matrix<double, kLocal, 1> jtr = j.transpose() * r;
          for (int a = 0; a < kLocal; ++a) {
            g_(index[a]) += w * jtr(a);
            for (int b = 0; b < kLocal; ++b) h_(index[a], index[b]) += w * jtj(a, b);
          }
        });
    const double prior = 1 / (options_.repeat_sigma_rad * options_.repeat_sigma_rad);
    for (int c = kSceneChangeSize; c < n_; ++c) {
      h_(c, c) += prior;
      g_(c) += prior * x_(c);
    }
  }

  Intrinsics k0_;
  std::vector<PoseData>& poses_;
  SceneCheckOptions options_;
  int n_;
  Eigen::VectorXd x_;
  Eigen::MatrixXd h_;
  Eigen::VectorXd g_;
};

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + static_cast<long>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// A robust sigma of the coordinates of every match's residual (1.4826 MAD).
double RobustSigma(const ChangeFit& fit, size_t poses) {
  std::vector<double> abs;
  for (size_t i = 0; i < poses; ++i) {
    for (const Eigen::Vector2d& r : fit.Residuals(i)) {
      abs.push_back(std::abs(r.x()));
      abs.push_back(std::abs(r.y()));
    }
  }
  return std::max(1.4826 * Median(abs), 1e-3);
}

Result<std::vector<PoseData>> PosesData(const Calibration& calibration,
                                        const std::vector<SceneCheckPose>& poses,
                                        const SceneCheckOptions& options) {
  if (poses.empty()) return MakeError(ErrorCode::kInvalidArgument, "a scene check needs poses");
  std::vector<PoseData> out;
  int total = 0;
  for (size_t i = 0; i < poses.size(); ++i) {
    const SceneCheckPose& pose = poses[i];
    if (pose.reference.size() != pose.now.size()) {
      return MakeError(ErrorCode::kInvalidArgument,
                       "pose " + std::to_string(i) + " has " +
                           std::to_string(pose.reference.size()) + " reference features and " +
                           std::to_string(pose.now.size()) + " seen now");
    }
    if (static_cast<int>(pose.now.size()) < options.min_matches) {
      return MakeError(ErrorCode::kDegenerate,
                       "only " + std::to_string(pose.now.size()) +
                           " of the reference's features were found again at pose " +
                           std::to_string(i) + " (at least " + std::to_string(options.min_matches) +
                           " are needed): the camera or the scene changed much; calibrate again");
    }
    PoseData d;
    d.pan_axis = AxisInCamera(calibration, pose.at, true);
    d.tilt_axis = AxisInCamera(calibration, pose.at, false);
    for (const Eigen::Vector2d& q : pose.reference) {
      d.rays.push_back(Unproject(calibration.intrinsics, q).homogeneous());
    }
    d.now = pose.now;
    d.inlier.assign(pose.now.size(), true);
    total += static_cast<int>(pose.now.size());
    out.push_back(std::move(d));
  }
  if (total < 3 * options.min_matches) {
    return MakeError(ErrorCode::kDegenerate,
                     "only " + std::to_string(total) +
                         " of the reference's features were found again (at least " +
                         std::to_string(3 * options.min_matches) +
                         " are needed): the camera or the scene changed much; calibrate again");
  }
  return out;
}

}  // namespace

Result<SceneCheck> CheckScene(const Calibration& calibration,
                              const std::vector<SceneCheckPose>& poses,
                              const SceneCheckOptions& options) {
  auto data = PosesData(calibration, poses, options);
  if (!data) return data.error();
  ChangeFit fit(calibration, *data, options);
  // The noise from every match, then the outliers left out, three times.
  double sigma = RobustSigma(fit, data->size());
  for (int round = 0; round < 3; ++round) {
    fit.Solve(sigma, true);
    sigma = RobustSigma(fit, data->size());
    for (size_t i = 0; i < data->size(); ++i) {
      const std::vector<Eigen::Vector2d> r = fit.Residuals(i);
      for (size_t j = 0; j < r.size(); ++j) {
        (*data)[i].inlier[j] = r[j].cwiseAbs().maxCoeff() <= options.gate_sigmas * sigma;
      }
    }
  }
  SceneCheck out;
  int coordinates = 0;
  for (size_t i = 0; i < data->size(); ++i) {
    const PoseData& p = (*data)[i];
    const int inliers = static_cast<int>(std::count(p.inlier.begin(), p.inlier.end(), true));
    if (inliers < options.min_matches) {
      return MakeError(ErrorCode::kDegenerate,
                       "only " + std::to_string(inliers) + " of the " +
                           std::to_string(p.now.size()) + " features found again at pose " +
                           std::to_string(i) +
                           " moved as the others did: is something in the scene moving?");
    }
    out.matches.push_back(static_cast<int>(p.now.size()));
    out.inliers.push_back(inliers);
    coordinates += 2 * inliers;
  }
  // The noise of a difference from the inliers' fit, then the final fit.
  fit.Solve(sigma, true);
  const int dof = coordinates - static_cast<int>(fit.x().size());
  double squares = fit.Cost(1.0) - fit.x().tail(fit.x().size() - kSceneChangeSize).squaredNorm() /
                                       (options.repeat_sigma_rad * options.repeat_sigma_rad);
  sigma = std::sqrt(std::max(squares, 1e-12) / std::max(dof, 1));
  fit.Solve(sigma, true);
  out.sigma_px = sigma;
  out.change = fit.x().head<kSceneChangeSize>();
  const Eigen::MatrixXd covariance = fit.normal().inverse();
  const Eigen::MatrixXd c = covariance.topLeftCorner(kSceneChangeSize, kSceneChangeSize);
  out.sigma = c.diagonal().cwiseSqrt();
  out.change_factor = std::sqrt(out.change.dot(c.ldlt().solve(out.change)) / kSceneChangeSize);
  // Nothing changed: the poses' errors alone.
  fit.Solve(sigma, false);
  out.factor = std::sqrt(fit.Cost(sigma) / coordinates);
  double radial = 0;
  for (size_t i = 0; i < data->size(); ++i) {
    const PoseData& p = (*data)[i];
    for (size_t j = 0; j < p.now.size(); ++j) {
      if (!p.inlier[j]) continue;
      radial += (p.now[j] - Project(calibration.intrinsics, p.rays[j])).squaredNorm();
    }
  }
  out.rms_px = std::sqrt(radial / (coordinates / 2));
  out.tolerance = options.tolerance;
  out.ok = out.factor <= options.tolerance && out.change_factor <= options.tolerance;
  return out;
}

nlohmann::json ToJson(const SceneCheck& check) {
  const SceneChangeVector& d = check.change;
  const SceneChangeVector& s = check.sigma;
  auto pair = [](double value, double sigma) { return nlohmann::json{value, sigma}; };
  const Eigen::Vector3d turn = d.tail<3>();
  return {{"verdict", check.ok ? "ok" : "changed"},
          {"factor", check.factor},
          {"change_factor", check.change_factor},
          {"tolerance", check.tolerance},
          {"sigma_px", check.sigma_px},
          {"rms_px", check.rms_px},
          {"matches", check.matches},
          {"inliers", check.inliers},
          {"change",
           {{"ku", pair(d(0), s(0))},
            {"kv", pair(d(1), s(1))},
            {"u0", pair(d(2), s(2))},
            {"v0", pair(d(3), s(3))},
            {"camera_turn_deg",
             {pair(RadToDeg(d(4)), RadToDeg(s(4))), pair(RadToDeg(d(5)), RadToDeg(s(5))),
              pair(RadToDeg(d(6)), RadToDeg(s(6)))}},
            {"camera_turn_angle_deg", RadToDeg(turn.norm())}}}};
}

}  // namespace pthead::calib
