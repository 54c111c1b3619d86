#include "pthead/calib/scene_solver.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <ceres/sphere_manifold.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <memory>

namespace pthead::calib {

namespace {

constexpr int kK = 4;  // ku, kv, u0, v0

// out = Ry(angle) p (rigid.h's RotationY).
template <typename T>
void TurnY(const T& angle, const T* p, T* out) {
  using std::cos, std::sin;
  const T c = cos(angle), s = sin(angle);
  out[0] = c * p[0] + s * p[2];
  out[1] = p[1];
  out[2] = -s * p[0] + c * p[2];
}

// Pixel residual of a point in the camera frame, the pinhole intrinsics
// from `k` and the distortion held.
struct Pixel {
  Eigen::Vector2d observed;
  std::array<double, kNumIntrinsics> held{};

  template <typename T>
  bool Residual(const T* k, const T* x_camera, T* residual) const {
    if (!(x_camera[2] > T(0))) return false;
    T intrinsics[kNumIntrinsics];
    for (int i = 0; i < kNumIntrinsics; ++i) {
      intrinsics[i] = i < kK ? k[i] : T(held[static_cast<size_t>(i)]);
    }
    T uv[2];
    ProjectPoint(intrinsics, x_camera, uv);
    residual[0] = uv[0] - observed.x();
    residual[1] = uv[1] - observed.y();
    return true;
  }
};

// The anchor view's own observation of its point: (x, y, 1) projected.
struct AnchorResidual {
  Pixel pixel;
  template <typename T>
  bool operator()(const T* k, const T* point, T* residual) const {
    const T x[3] = {point[0], point[1], T(1)};
    return pixel.Residual(k, x, residual);
  }
};

// base_from_robot at (pan, tilt) of a point p scaled by rho (kinematics.h):
// Ry(pan) (d + Exp(tilt a) (p - d)), a = Rz(skew) x, d = (0, 0, offset)
// (the ideal kinematics: skew and offset 0); `inverse`: robot_from_base.
template <typename T>
void BaseFromRobotScaled(const T& pan, const T& tilt, const T* axes, const T& rho, bool inverse,
                         const T* p, T* out) {
  using std::cos, std::sin;
  const T a[3] = {cos(axes[0]), sin(axes[0]), T(0)};
  const T d = axes[1] * rho;
  if (!inverse) {
    const T shifted[3] = {p[0], p[1], p[2] - d};
    const T turn[3] = {tilt * a[0], tilt * a[1], tilt * a[2]};
    T tilted[3];
    ceres::AngleAxisRotatePoint(turn, shifted, tilted);
    tilted[2] += d;
    TurnY(pan, tilted, out);
    return;
  }
  T panned[3];
  TurnY(-pan, p, panned);
  panned[2] -= d;
  const T turn[3] = {-tilt * a[0], -tilt * a[1], -tilt * a[2]};
  ceres::AngleAxisRotatePoint(turn, panned, out);
  out[2] += d;
}

// Another view's observation: the anchor's point through the head's
// motion, in homogeneous coordinates (the inverse depth as the scale).
struct ViewResidual {
  Pixel pixel;
  PanTilt anchor, view;
  double offset_m;

  template <typename T>
  bool operator()(const T* k, const T* rotation, const T* direction, const T* axes,
                  const T* anchor_correction, const T* view_correction, const T* point,
                  T* residual) const {
    const T pc[3] = {point[0], point[1], T(1)};
    const T rho = point[2];
    const T c[3] = {T(offset_m) * direction[0], T(offset_m) * direction[1],
                    T(offset_m) * direction[2]};
    // robot_from_camera: R^T p + c, scaled by rho.
    const T minus[3] = {-rotation[0], -rotation[1], -rotation[2]};
    T pr[3];
    ceres::AngleAxisRotatePoint(minus, pc, pr);
    for (int i = 0; i < 3; ++i) pr[i] += c[i] * rho;
    // base_from_robot(a), then robot_from_base(k).
    T base[3], rk[3];
    BaseFromRobotScaled(T(anchor.pan_rad) + anchor_correction[0],
                        T(anchor.tilt_rad) + anchor_correction[1], axes, rho, false, pr, base);
    BaseFromRobotScaled(T(view.pan_rad) + view_correction[0], T(view.tilt_rad) + view_correction[1],
                        axes, rho, true, base, rk);
    // camera_from_robot: R (p - c).
    const T q[3] = {rk[0] - c[0] * rho, rk[1] - c[1] * rho, rk[2] - c[2] * rho};
    T xk[3];
    ceres::AngleAxisRotatePoint(rotation, q, xk);
    return pixel.Residual(k, xk, residual);
  }
};

// A view's angle correction against its prior, in pixels: the pixel
// residuals are in pixels, so the prior is weighed as (correction /
// encoder sigma) * the feature's sigma, which `*px_per_sigma` holds (the
// solve sets it from its own residuals, see Solve).
struct AnglePrior {
  double inv_sigma;
  const double* px_per_sigma;
  template <typename T>
  bool operator()(const T* correction, T* residual) const {
    residual[0] = correction[0] * (inv_sigma * *px_per_sigma);
    residual[1] = correction[1] * (inv_sigma * *px_per_sigma);
    return true;
  }
};

Status Check(const SceneProblem& p) {
  if (p.angles.size() < 3) {
    return MakeError(ErrorCode::kInvalidArgument, "a scene calibration needs 3 views or more");
  }
  int seen_twice = 0;
  for (const auto& track : p.tracks) {
    for (const SceneObservation& o : track) {
      if (o.view < 0 || static_cast<size_t>(o.view) >= p.angles.size()) {
        return MakeError(ErrorCode::kInvalidArgument, "a track names view " +
                                                          std::to_string(o.view) + " of " +
                                                          std::to_string(p.angles.size()));
      }
    }
    for (size_t i = 1; i < track.size(); ++i) {
      for (size_t j = 0; j < i; ++j) {
        if (track[i].view == track[j].view) {
          return MakeError(ErrorCode::kInvalidArgument,
                           "a track sees view " + std::to_string(track[i].view) + " twice");
        }
      }
    }
    seen_twice += track.size() >= 2;
  }
  if (seen_twice < 20) {
    return MakeError(ErrorCode::kDegenerate,
                     std::to_string(seen_twice) +
                         " scene points are seen in two views or more, and at least 20 are "
                         "needed: point the head at a textured, static scene");
  }
  return {};
}

// The covariance of the camera blocks (the first `camera` columns of the
// Jacobian `J` at the residuals `r`, both as the solve weighed them), the
// points' blocks of 3 columns each after them eliminated. Rows before
// `pixel_rows` are pixels; the rest are priors whose residuals have, at
// the truth, the variance `prior_variance`.
//
// A feature's position error is not independent from view to view: the
// same patch seen in many views errs alike, so a model of independent
// pixel noise makes the sigmas too small. Each track is therefore taken as
// one sample (a cluster-robust "sandwich" covariance), with no noise level
// assumed:
//   S = Hcc - sum_j Hcp_j Hpp_j^-1 Hpc_j               (the Schur complement)
//   g_j = gc_j - Hcp_j Hpp_j^-1 gp_j     (track j's score, its point eliminated)
//   covariance = S^-1 (sum_j g_j g_j^T + prior_variance Hprior) S^-1
// gc_j and gp_j are J^T r over track j's rows in the camera's and in the
// point's columns; Hprior is the priors' rows' J^T J (the last term is
// their score's variance when the truth is drawn from them).
Eigen::MatrixXd CameraCovariance(const ceres::CRSMatrix& J, const std::vector<double>& r,
                                 int camera, int pixel_rows, double prior_variance) {
  const int points = (J.num_cols - camera) / 3;
  Eigen::MatrixXd Hcc = Eigen::MatrixXd::Zero(camera, camera);
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(camera, camera);
  struct Track {
    Eigen::Matrix3d Hpp = Eigen::Matrix3d::Zero();
    Eigen::MatrixXd Hcp;
    Eigen::VectorXd gc;
    Eigen::Vector3d gp = Eigen::Vector3d::Zero();
  };
  std::vector<Track> tracks(static_cast<size_t>(points));
  for (int row = 0; row < J.num_rows; ++row) {
    const double residual = r[static_cast<size_t>(row)];
    std::vector<std::pair<int, double>> jc;
    Eigen::Vector3d jp = Eigen::Vector3d::Zero();
    int point = -1;
    for (int e = J.rows[static_cast<size_t>(row)]; e < J.rows[static_cast<size_t>(row) + 1]; ++e) {
      const int c = J.cols[static_cast<size_t>(e)];
      const double v = J.values[static_cast<size_t>(e)];
      if (c < camera) {
        jc.emplace_back(c, v);
      } else {
        point = (c - camera) / 3;
        jp((c - camera) % 3) = v;
      }
    }
    for (const auto& [a, va] : jc) {
      for (const auto& [b, vb] : jc) {
        Hcc(a, b) += va * vb;
        if (row >= pixel_rows) meat(a, b) += prior_variance * va * vb;
      }
    }
    if (point < 0) continue;
    Track& t = tracks[static_cast<size_t>(point)];
    if (t.Hcp.size() == 0) {
      t.Hcp = Eigen::MatrixXd::Zero(camera, 3);
      t.gc = Eigen::VectorXd::Zero(camera);
    }
    for (const auto& [a, va] : jc) {
      t.Hcp.row(a) += va * jp.transpose();
      t.gc(a) += va * residual;
    }
    t.Hpp += jp * jp.transpose();
    t.gp += jp * residual;
  }
  Eigen::MatrixXd S = Hcc;
  for (const Track& t : tracks) {
    if (t.Hcp.size() == 0) continue;
    const auto Hpp = t.Hpp.ldlt();
    S -= t.Hcp * Hpp.solve(t.Hcp.transpose());
    const Eigen::VectorXd g = t.gc - t.Hcp * Hpp.solve(t.gp);
    meat += g * g.transpose();
  }
  const Eigen::MatrixXd S_inverse = S.ldlt().solve(Eigen::MatrixXd::Identity(camera, camera));
  return S_inverse * meat * S_inverse;
}

// The unknowns (their addresses are Ceres' parameter blocks: they stay put)
// and the residual blocks of the angle priors and of each track's pixels.
struct Blocks {
  std::array<double, kNumIntrinsics> start{};  // the distortion held
  std::array<double, kK> k{};
  Eigen::Vector3d rotation, direction;
  std::array<double, 2> axes{};  // the tilt axis' skew (rad) and offset (m); held for ideal
  bool axes_free = false;
  std::vector<std::array<double, 2>> corrections;
  std::vector<std::array<double, 3>> points;
  std::vector<ceres::ResidualBlockId> priors;
  // Each point's pixel blocks; emptied when its track is dropped as a misfit.
  std::vector<std::vector<ceres::ResidualBlockId>> tracks;
  double feature_sigma_px = 0;  // a coordinate's, weighing the angle priors (Solve sets it)
};

void AddResiduals(const SceneProblem& p, const SceneSolveOptions& o, Blocks& b,
                  ceres::Problem& problem) {
  ceres::LossFunction* loss = new ceres::HuberLoss(o.huber_px);  // owned by the problem
  b.points.reserve(p.tracks.size());
  for (const auto& track : p.tracks) {
    if (track.size() < 2) continue;
    const SceneObservation& anchor = track.front();
    const Eigen::Vector2d xy = Unproject(o.start, anchor.pixel);
    b.points.push_back({xy.x(), xy.y(), 1.0 / o.start_depth_m});
    double* point = b.points.back().data();
    std::vector<ceres::ResidualBlockId>& rows = b.tracks.emplace_back();
    rows.push_back(
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<AnchorResidual, 2, kK, 3>(
                                     new AnchorResidual{{anchor.pixel, b.start}}),
                                 loss, b.k.data(), point));
    for (size_t n = 1; n < track.size(); ++n) {
      const SceneObservation& obs = track[n];
      auto* cost = new ceres::AutoDiffCostFunction<ViewResidual, 2, kK, 3, 3, 2, 2, 2, 3>(
          new ViewResidual{{obs.pixel, b.start},
                           p.angles[static_cast<size_t>(anchor.view)],
                           p.angles[static_cast<size_t>(obs.view)],
                           o.offset_m});
      rows.push_back(problem.AddResidualBlock(
          cost, loss, b.k.data(), b.rotation.data(), b.direction.data(), b.axes.data(),
          b.corrections[static_cast<size_t>(anchor.view)].data(),
          b.corrections[static_cast<size_t>(obs.view)].data(), point));
    }
  }
  problem.SetManifold(b.direction.data(), new ceres::SphereManifold<3>());
  if (!b.axes_free && problem.HasParameterBlock(b.axes.data())) {
    problem.SetParameterBlockConstant(b.axes.data());
  }
  for (auto& c : b.corrections) {
    if (!problem.HasParameterBlock(c.data())) continue;
    b.priors.push_back(problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<AnglePrior, 2, 2>(
            new AnglePrior{1.0 / std::max(o.encoder_sigma_rad, 1e-9), &b.feature_sigma_px}),
        nullptr, c.data()));
  }
}

// The pixel blocks of the tracks still in the problem, track by track.
std::vector<ceres::ResidualBlockId> PixelBlocks(const Blocks& b) {
  std::vector<ceres::ResidualBlockId> out;
  for (const auto& track : b.tracks) out.insert(out.end(), track.begin(), track.end());
  return out;
}

// How many points are still in the problem.
int LivePoints(const Blocks& b) {
  return static_cast<int>(
      std::count_if(b.tracks.begin(), b.tracks.end(), [](const auto& t) { return !t.empty(); }));
}

// The pixel residuals without the loss, in PixelBlocks' order.
std::vector<double> PixelResiduals(ceres::Problem& problem, const Blocks& b) {
  ceres::Problem::EvaluateOptions evaluate;
  evaluate.apply_loss_function = false;
  evaluate.residual_blocks = PixelBlocks(b);
  std::vector<double> residuals;
  problem.Evaluate(evaluate, nullptr, &residuals, nullptr, nullptr);
  return residuals;
}

// The RMS of the pixel residuals the loss took as inliers (within 3
// huber), and how many they are.
double InlierRms(const std::vector<double>& residuals, double huber_px, int* inliers) {
  double ss = 0;
  int n = 0;
  for (size_t i = 0; i + 1 < residuals.size(); i += 2) {
    const double r2 = residuals[i] * residuals[i] + residuals[i + 1] * residuals[i + 1];
    if (r2 > 9 * huber_px * huber_px) continue;
    ss += r2;
    ++n;
  }
  *inliers = n;
  return n > 0 ? std::sqrt(ss / n) : 0;
}

Eigen::Matrix3d Hat(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// SO(3)'s right Jacobian: Exp(a + d) = Exp(a) Exp(Jr(a) d) to first order.
Eigen::Matrix3d RightJacobian(const Eigen::Vector3d& a) {
  const double theta = a.norm();
  const Eigen::Matrix3d K = Hat(a);
  if (theta < 1e-8) return Eigen::Matrix3d::Identity() - 0.5 * K;
  return Eigen::Matrix3d::Identity() - (1 - std::cos(theta)) / (theta * theta) * K +
         (theta - std::sin(theta)) / (theta * theta * theta) * K * K;
}

// The covariance of the solver's first camera coordinates (k, the rotation
// vector, the direction's tangent, and the axes' skew and offset when
// free) in the chart solver's: the rotation as R Exp(r), and the
// translation t = -R L d moved by both: dt = R [L d]x dr - R L P dd, P the
// sphere's tangent basis at d; the axes as they are.
Covariance InChartCoordinates(const Eigen::MatrixXd& cov, const Blocks& b, double offset_m) {
  const int axes = b.axes_free ? 2 : 0;
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(10 + axes, 9 + axes);
  M.topLeftCorner<4, 4>().setIdentity();
  const Eigen::Matrix3d Jr = RightJacobian(b.rotation);
  M.block<3, 3>(4, 4) = Jr;
  const Eigen::Matrix3d R = RotationFromVector(b.rotation);
  const Eigen::Vector3d v = offset_m * b.direction;
  Eigen::Matrix<double, 3, 2, Eigen::RowMajor> P;
  ceres::SphereManifold<3>().PlusJacobian(b.direction.data(), P.data());
  M.block<3, 3>(7, 4) = R * Hat(v) * Jr;
  M.block<3, 2>(7, 7) = -offset_m * R * P;
  std::vector<std::string> names = {"ku",
                                    "kv",
                                    "u0",
                                    "v0",
                                    "camera_from_robot.rx",
                                    "camera_from_robot.ry",
                                    "camera_from_robot.rz",
                                    "camera_from_robot.tx",
                                    "camera_from_robot.ty",
                                    "camera_from_robot.tz"};
  if (b.axes_free) {
    M.bottomRightCorner<2, 2>().setIdentity();
    names.insert(names.end(), {"axis_skew", "axis_offset"});
  }
  const Eigen::MatrixXd c = cov.topLeftCorner(9 + axes, 9 + axes);
  return {names, M * c * M.transpose()};
}

// The unknowns besides the points: k, the rotation, the direction, the
// axes when free, and the corrections of the views that have any.
std::vector<double*> CameraBlocks(ceres::Problem& problem, Blocks& b) {
  std::vector<double*> blocks = {b.k.data(), b.rotation.data(), b.direction.data()};
  if (b.axes_free) blocks.push_back(b.axes.data());
  for (auto& c : b.corrections) {
    if (problem.HasParameterBlock(c.data())) blocks.push_back(c.data());
  }
  return blocks;
}

// Their tangent size.
int CameraSize(ceres::Problem& problem, Blocks& b) {
  int size = 0;
  for (double* block : CameraBlocks(problem, b)) size += problem.ParameterBlockTangentSize(block);
  return size;
}

// The sigmas into *out: the camera blocks first (k, the rotation, the
// direction's two tangent dimensions, the corrections), then the points.
void Sigmas(ceres::Problem& problem, Blocks& b, double offset_m, SceneSolution* out) {
  std::vector<double*> blocks = CameraBlocks(problem, b);
  const int camera = CameraSize(problem, b);
  for (auto& point : b.points) {
    if (problem.HasParameterBlock(point.data())) blocks.push_back(point.data());
  }
  std::vector<ceres::ResidualBlockId> rows = PixelBlocks(b);
  const int pixel_rows = 2 * static_cast<int>(rows.size());
  rows.insert(rows.end(), b.priors.begin(), b.priors.end());
  ceres::Problem::EvaluateOptions weighted;
  weighted.parameter_blocks = blocks;
  weighted.residual_blocks = rows;
  weighted.apply_loss_function = true;
  ceres::CRSMatrix jacobian;
  std::vector<double> residuals;
  problem.Evaluate(weighted, nullptr, &residuals, nullptr, &jacobian);
  const Eigen::MatrixXd cov = CameraCovariance(jacobian, residuals, camera, pixel_rows,
                                               b.feature_sigma_px * b.feature_sigma_px);
  out->covariance = InChartCoordinates(cov, b, offset_m);
  const Eigen::MatrixXd& c = out->covariance.matrix;
  for (int i = 0; i < 4; ++i) out->sigma_intrinsics[static_cast<size_t>(i)] = std::sqrt(c(i, i));
  for (int i = 0; i < 3; ++i) out->sigma_rotation_deg(i) = RadToDeg(std::sqrt(c(4 + i, 4 + i)));
}

// The stopping rule: what is asked for is the camera, not the points. Far
// points' inverse depths creep along a flat valley for a hundred
// iterations that move ku by less than a thousandth of a pixel; the solve
// stops once three iterations in a row have moved ku, kv, u0 and v0 by at
// most `px` and the mounting's rotation by at most `rad`.
class CameraSettled : public ceres::IterationCallback {
 public:
  CameraSettled(const Blocks& b, double px, double rad)
      : b_(b), px_(px), rad_(rad), k_(b.k), rotation_(b.rotation) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    if (!s.step_is_successful) return ceres::SOLVER_CONTINUE;
    double dk = 0;
    for (size_t i = 0; i < b_.k.size(); ++i) dk = std::max(dk, std::abs(b_.k[i] - k_[i]));
    const double dr = (b_.rotation - rotation_).norm();
    k_ = b_.k;
    rotation_ = b_.rotation;
    still_ = dk <= px_ && dr <= rad_ ? still_ + 1 : 0;
    if (still_ < 3) return ceres::SOLVER_CONTINUE;
    settled_ = true;
    return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
  }
  [[nodiscard]] bool settled() const { return settled_; }

 private:
  const Blocks& b_;
  const double px_, rad_;
  std::array<double, kK> k_;
  Eigen::Vector3d rotation_;
  int still_ = 0;
  bool settled_ = false;
};

// A coordinate's noise from the inliers' residuals, counting the unknowns
// they fit (3 a point, and the camera's): rms^2 n / (2 n - 3 points - camera),
// n the inliers.
double FeatureSigma(double rms_px, int inliers, int points, int camera) {
  const double dof = 2.0 * inliers - 3.0 * points - camera;
  if (dof <= 0) return rms_px / std::sqrt(2.0);
  return rms_px * std::sqrt(inliers / dof);
}

// Solves, then weighs the angle priors by the feature noise the residuals
// show and solves again from there when it differs from the weight used
// by more than a fifth. The pixel residuals it ends with go into *residuals.
ceres::Solver::Summary Solve(ceres::Problem& problem, Blocks& b, const SceneSolveOptions& o,
                             SceneSolution* out, std::vector<double>* residuals) {
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::SPARSE_SCHUR;
  options.max_num_iterations = o.max_iterations;
  options.num_threads = 2;
  options.function_tolerance = 1e-10;
  options.logging_type = ceres::SILENT;
  options.update_state_every_iteration = true;
  if (b.feature_sigma_px <= 0) b.feature_sigma_px = o.feature_sigma_px;  // kept between rounds
  ceres::Solver::Summary summary;
  for (int pass = 0; pass < 2; ++pass) {
    CameraSettled settled(b, o.settled_px, o.settled_rad);
    options.callbacks = {&settled};
    ceres::Solve(options, &problem, &summary);
    out->iterations += static_cast<int>(summary.iterations.size());
    out->solve_time_s += summary.total_time_in_seconds;
    if (!summary.IsSolutionUsable()) return summary;
    out->termination = summary.message;
    if (settled.settled()) {
      char text[160];
      std::snprintf(text, sizeof text,
                    "the camera settled: three iterations in a row moved ku, kv, u0 and v0 by at "
                    "most %g px and the mounting by at most %g rad",
                    o.settled_px, o.settled_rad);
      out->termination = text;
    }
    *residuals = PixelResiduals(problem, b);
    out->rms_px = InlierRms(*residuals, o.huber_px, &out->inliers);
    const double sigma =
        FeatureSigma(out->rms_px, out->inliers, LivePoints(b), CameraSize(problem, b));
    if (pass == 1 || std::abs(sigma / b.feature_sigma_px - 1) <= 0.2) break;
    b.feature_sigma_px = sigma;
  }
  out->feature_sigma_px = b.feature_sigma_px;
  return summary;
}

// The chi-square a track of `dof` degrees of freedom exceeds with
// probability about 1e-4 (Wilson and Hilferty's cube-root approximation).
double ChiSquareLimit(int dof) {
  constexpr double kZ = 3.72;  // the normal's upper 1e-4 point
  const double c = 2.0 / (9.0 * dof);
  return dof * std::pow(1 - c + kZ * std::sqrt(c), 3);
}

// Drops the tracks whose residuals, whitened by the feature sigma, are
// more than a static point's could be: a point on something that moved
// between views fits each view within the robust loss' scale, but its
// track as a whole does not. `residuals` are the pixel residuals, in
// PixelBlocks' order. Their residual blocks leave the problem (their points
// leave it too). Returns how many went, and adds their observations to
// *observations.
int DropMisfitTracks(ceres::Problem& problem, Blocks& b, const std::vector<double>& residuals,
                     int* observations) {
  const double variance = b.feature_sigma_px * b.feature_sigma_px;
  size_t row = 0;
  int dropped = 0;
  for (size_t j = 0; j < b.tracks.size(); ++j) {
    std::vector<ceres::ResidualBlockId>& track = b.tracks[j];
    if (track.empty()) continue;
    double chi2 = 0;
    for (size_t i = 0; i < 2 * track.size(); ++i, ++row) chi2 += residuals[row] * residuals[row];
    chi2 /= variance;
    const int dof = 2 * static_cast<int>(track.size()) - 3;
    if (dof > 0 && chi2 > ChiSquareLimit(dof)) {
      for (ceres::ResidualBlockId id : track) problem.RemoveResidualBlock(id);
      problem.RemoveParameterBlock(b.points[j].data());
      *observations += static_cast<int>(track.size());
      track.clear();
      ++dropped;
    }
  }
  return dropped;
}

}  // namespace

Result<SceneSolution> SolveScene(const SceneProblem& p, const SceneSolveOptions& o) {
  if (Status s = Check(p); !s) return s.error();
  Blocks b;
  b.start = o.start.ToArray();
  b.k = {b.start[kKu], b.start[kKv], b.start[kU0], b.start[kV0]};
  b.rotation = VectorFromRotation(o.camera_from_robot.R);
  b.direction = -(o.camera_from_robot.R.transpose() * o.camera_from_robot.t);
  b.direction = b.direction.norm() > 0 ? b.direction.normalized() : Eigen::Vector3d(0, -1, 0);
  b.corrections.assign(p.angles.size(), {0, 0});
  b.axes_free = o.kinematics.model == KinematicsModel::kAxes;
  b.axes = {o.kinematics.axis_skew_rad, o.kinematics.axis_offset_m};
  ceres::Problem::Options problem_options;
  problem_options.enable_fast_removal = true;  // misfit tracks leave it
  ceres::Problem problem(problem_options);
  AddResiduals(p, o, b, problem);
  SceneSolution out;
  // Solved, then solved again without the tracks that misfit (a few rounds:
  // once the moving points' pull is gone, more of them stand out).
  std::vector<double> residuals;
  for (int round = 0;; ++round) {
    const ceres::Solver::Summary summary = Solve(problem, b, o, &out, &residuals);
    if (!summary.IsSolutionUsable()) {
      return MakeError(ErrorCode::kNoConvergence, "the scene solve failed: " + summary.message);
    }
    if (round == o.misfit_rounds) break;
    const int dropped = DropMisfitTracks(problem, b, residuals, &out.misfit_observations);
    out.misfit_tracks += dropped;
    if (dropped == 0) break;
  }
  out.intrinsics = o.start;
  out.intrinsics.ku = b.k[0];
  out.intrinsics.kv = b.k[1];
  out.intrinsics.u0 = b.k[2];
  out.intrinsics.v0 = b.k[3];
  out.camera_from_robot.R = RotationFromVector(b.rotation);
  out.camera_from_robot.t = -(out.camera_from_robot.R * (o.offset_m * b.direction));
  for (const auto& c : b.corrections) out.corrections.push_back({c[0], c[1]});
  out.kinematics = {o.kinematics.model, b.axes[0], b.axes[1]};
  out.observations = static_cast<int>(PixelBlocks(b).size());
  out.points = LivePoints(b);
  Sigmas(problem, b, o.offset_m, &out);
  return out;
}

}  // namespace pthead::calib
