#include "pthead/calib/closed_form.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <limits>

#include "pthead/calib/solver.h"

namespace pthead::calib {
namespace {

constexpr int kMinPoints = 7;  // the paper's n >= 7

// Solves A x = b in the least-squares sense with columns scaled to unit norm,
// since the columns mix pixels, metres and their products.
Eigen::VectorXd ScaledLeastSquares(const Eigen::MatrixXd& A, const Eigen::VectorXd& b) {
  Eigen::VectorXd scale = A.colwise().norm().transpose();
  for (Eigen::Index i = 0; i < scale.size(); ++i) {
    if (scale(i) == 0) scale(i) = 1;
  }
  const Eigen::MatrixXd As = A * scale.cwiseInverse().asDiagonal();
  const Eigen::VectorXd xs = As.colPivHouseholderQr().solve(b);
  return xs.cwiseQuotient(scale);
}

// The centroid of a point cloud and the eigen-decomposition of its scatter
// matrix (eigenvalues ascending).
struct PrincipalAxes {
  Eigen::Vector3d mean;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> scatter;
};

PrincipalAxes Principal(const std::vector<Eigen::Vector3d>& points) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const auto& p : points) scatter += (p - mean) * (p - mean).transpose();
  return {mean, Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter)};
}

// Ratio of the smallest to the largest spread of a point cloud: 0 for
// coplanar points.
double Flatness(const std::vector<Eigen::Vector3d>& points) {
  const Eigen::Vector3d ev = Principal(points).scatter.eigenvalues();
  return ev(2) > 0 ? std::sqrt(std::max(ev(0), 0.0) / ev(2)) : 0.0;
}

// plane_from_world for coplanar points: z = 0 on the plane.
Rigid PlaneFromWorld(const std::vector<Eigen::Vector3d>& points) {
  bool on_z0 = std::all_of(points.begin(), points.end(),
                           [](const Eigen::Vector3d& p) { return std::abs(p.z()) < 1e-12; });
  if (on_z0) return Rigid::Identity();
  const PrincipalAxes axes = Principal(points);
  Eigen::Matrix3d world_R_plane;
  world_R_plane.col(0) = axes.scatter.eigenvectors().col(2);
  world_R_plane.col(1) = axes.scatter.eigenvectors().col(1);
  world_R_plane.col(2) = world_R_plane.col(0).cross(world_R_plane.col(1));
  return Rigid{world_R_plane, axes.mean}.Inverse();
}

Eigen::Vector3d UnitAxis(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis();
}

Status CheckViewData(const View& view, size_t index) {
  if (view.world.size() != view.image.size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "view " + std::to_string(index) + " has " + std::to_string(view.world.size()) +
                         " chart points but " + std::to_string(view.image.size()) +
                         " image points");
  }
  if (view.world.size() < kMinPoints) {
    return MakeError(ErrorCode::kDegenerate,
                     "view " + std::to_string(index) + " has " + std::to_string(view.world.size()) +
                         " points; the calibration needs at least 7 in every view");
  }
  return {};
}

}  // namespace

Result<ViewEstimate> EstimateViewLinear(const std::vector<Eigen::Vector3d>& world,
                                        const std::vector<Eigen::Vector2d>& image) {
  const size_t n = world.size();
  if (n < kMinPoints || image.size() != n) {
    return MakeError(ErrorCode::kDegenerate,
                     "equation (9) needs at least 7 points with their image positions");
  }
  if (Flatness(world) < 1e-3) {
    return MakeError(ErrorCode::kDegenerate,
                     "the chart points are coplanar: equation (9) needs non-coplanar points");
  }
  // Unknowns a1..a11 in that order; two rows per point.
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(static_cast<Eigen::Index>(2 * n), 11);
  Eigen::VectorXd b(static_cast<Eigen::Index>(2 * n));
  for (size_t i = 0; i < n; ++i) {
    const auto r = static_cast<Eigen::Index>(2 * i);
    const Eigen::Vector3d& p = world[i];
    const double u = image[i].x(), v = image[i].y();
    A.row(r) << -u * p.x(), -u * p.y(), -u * p.z(), p.x(), p.y(), p.z(), 1, 0, 0, 0, 0;
    A.row(r + 1) << -v * p.x(), -v * p.y(), -v * p.z(), 0, 0, 0, 0, p.x(), p.y(), p.z(), 1;
    b(r) = u;
    b(r + 1) = v;
  }
  const Eigen::VectorXd a = ScaledLeastSquares(A, b);
  const Eigen::Vector3d a123 = a.segment<3>(0);
  const Eigen::Vector3d a456 = a.segment<3>(3);
  const Eigen::Vector3d a8910 = a.segment<3>(7);
  if (!a.allFinite() || a123.norm() == 0) {
    return MakeError(ErrorCode::kDegenerate, "equation (9) has no unique solution for this view");
  }
  // |t3| from the unit norm of r3; its sign puts the chart in front (z > 0).
  double t3 = 1.0 / a123.norm();
  double depth_sign = 0;
  for (const auto& p : world) depth_sign += a123.dot(p) + 1.0;
  if (depth_sign < 0) t3 = -t3;

  const Eigen::Vector3d r3 = a123 * t3;
  const double u0 = t3 * a456.dot(r3);
  const double v0 = t3 * a8910.dot(r3);
  const Eigen::Vector3d ku_r1 = t3 * a456 - u0 * r3;
  const Eigen::Vector3d kv_r2 = t3 * a8910 - v0 * r3;
  const double ku = ku_r1.norm();
  const double kv = kv_r2.norm();
  if (ku <= 0 || kv <= 0) {
    return MakeError(ErrorCode::kDegenerate, "equation (9) gave a zero focal length");
  }
  Eigen::Matrix3d R;
  R.row(0) = ku_r1 / ku;
  R.row(1) = kv_r2 / kv;
  R.row(2) = r3;
  const double t1 = t3 * (a(6) - u0) / ku;
  const double t2 = t3 * (a(10) - v0) / kv;

  ViewEstimate out;
  out.intrinsics.ku = ku;
  out.intrinsics.kv = kv;
  out.intrinsics.u0 = u0;
  out.intrinsics.v0 = v0;
  out.camera_from_world = Rigid{NearestRotation(R), Eigen::Vector3d(t1, t2, t3)};
  return out;
}

namespace {

// The similarity that moves points' centroid to the origin and their mean
// distance from it to sqrt(2) (Hartley's normalisation, which makes the DLT's
// equations well conditioned whatever the units).
Eigen::Matrix3d Normalising(const std::vector<Eigen::Vector2d>& points) {
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  for (const auto& p : points) centroid += p;
  centroid /= static_cast<double>(points.size());
  double mean = 0;
  for (const auto& p : points) mean += (p - centroid).norm();
  mean /= static_cast<double>(points.size());
  const double s = mean > 0 ? std::sqrt(2.0) / mean : 1.0;
  Eigen::Matrix3d T;
  T << s, 0, -s * centroid.x(), 0, s, -s * centroid.y(), 0, 0, 1;
  return T;
}

}  // namespace

// The direct linear transform on normalised points: each pair gives two rows
// of A h = 0, h the homography's nine entries, solved by the right singular
// vector of A's smallest singular value.
Result<Eigen::Matrix3d> EstimateHomography(const std::vector<Eigen::Vector2d>& plane,
                                           const std::vector<Eigen::Vector2d>& image) {
  if (plane.size() < 4 || plane.size() != image.size()) {
    return MakeError(ErrorCode::kDegenerate, "a homography needs at least 4 point pairs");
  }
  const Eigen::Matrix3d Tp = Normalising(plane), Ti = Normalising(image);
  Eigen::MatrixXd A(2 * static_cast<Eigen::Index>(plane.size()), 9);
  for (size_t i = 0; i < plane.size(); ++i) {
    const Eigen::Vector3d x = Tp * plane[i].homogeneous();
    const Eigen::Vector3d y = Ti * image[i].homogeneous();
    const auto r = 2 * static_cast<Eigen::Index>(i);
    A.row(r) << x.transpose(), 0, 0, 0, -y.x() * x.transpose();
    A.row(r + 1) << 0, 0, 0, x.transpose(), -y.y() * x.transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::VectorXd sv = svd.singularValues();
  // A rank below 8 (points on a line, or fewer than four in general
  // position) leaves more than one homography.
  if (sv(7) <= 1e-10 * sv(0)) {
    return MakeError(ErrorCode::kDegenerate, "the chart points do not determine a homography");
  }
  const Eigen::VectorXd h = svd.matrixV().col(8);
  Eigen::Matrix3d Hn;
  Hn << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), h(8);
  Eigen::Matrix3d H = Ti.inverse() * Hn * Tp;
  if (std::abs(H(2, 2)) < std::numeric_limits<double>::min()) {
    return MakeError(ErrorCode::kDegenerate, "the chart points do not determine a homography");
  }
  H /= H(2, 2);
  return H;
}

Rigid PoseFromHomography(const Eigen::Matrix3d& image_from_plane, const Eigen::Matrix3d& K) {
  const Eigen::Matrix3d M = K.inverse() * image_from_plane;
  double lambda = 2.0 / (M.col(0).norm() + M.col(1).norm());
  if (M(2, 2) * lambda < 0) lambda = -lambda;  // chart origin in front: t.z > 0
  Eigen::Matrix3d R;
  R.col(0) = lambda * M.col(0);
  R.col(1) = lambda * M.col(1);
  R.col(2) = R.col(0).cross(R.col(1));
  return Rigid{NearestRotation(R), lambda * M.col(2)};
}

Result<double> EstimateFocalFromRotations(const std::vector<Eigen::Matrix3d>& image_from_plane,
                                          const std::vector<Eigen::Matrix3d>& base_from_robot_R,
                                          const Eigen::Vector2d& pp) {
  const size_t n = image_from_plane.size();
  std::vector<std::pair<size_t, size_t>> pairs;
  std::vector<double> robot_angle;
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = i + 1; j < n; ++j) {
      const double angle = RotationAngle(base_from_robot_R[j].transpose() * base_from_robot_R[i]);
      if (angle > DegToRad(0.2)) {
        pairs.emplace_back(i, j);
        robot_angle.push_back(angle);
      }
    }
  }
  if (pairs.empty()) {
    return MakeError(ErrorCode::kDegenerate,
                     "the robot did not rotate between views, so the focal length of a planar "
                     "chart cannot be estimated");
  }
  auto cost = [&](double f) {
    Eigen::Matrix3d K;
    K << f, 0, pp.x(), 0, f, pp.y(), 0, 0, 1;
    std::vector<Eigen::Matrix3d> R(n);
    for (size_t i = 0; i < n; ++i) R[i] = PoseFromHomography(image_from_plane[i], K).R;
    double sum = 0;
    for (size_t k = 0; k < pairs.size(); ++k) {
      const double d =
          RotationAngle(R[pairs[k].second] * R[pairs[k].first].transpose()) - robot_angle[k];
      sum += d * d;
    }
    return sum;
  };
  // Scan log(f) over focal lengths from 0.05 to 50 times the principal point's
  // distance from the origin (about half the image width), then golden-section.
  const double base = std::max(pp.norm(), 1.0);
  const double lo = std::log(0.05 * base), hi = std::log(50.0 * base);
  const int steps = 400;
  int best = 0;
  double best_cost = std::numeric_limits<double>::infinity();
  for (int s = 0; s <= steps; ++s) {
    const double c = cost(std::exp(lo + (hi - lo) * s / steps));
    if (c < best_cost) {
      best_cost = c;
      best = s;
    }
  }
  double a = lo + (hi - lo) * std::max(best - 1, 0) / steps;
  double b = lo + (hi - lo) * std::min(best + 1, steps) / steps;
  const double g = (std::sqrt(5.0) - 1) / 2;
  double x1 = b - g * (b - a), x2 = a + g * (b - a);
  double c1 = cost(std::exp(x1)), c2 = cost(std::exp(x2));
  for (int it = 0; it < 100 && b - a > 1e-12; ++it) {
    if (c1 < c2) {
      b = x2;
      x2 = x1;
      c2 = c1;
      x1 = b - g * (b - a);
      c1 = cost(std::exp(x1));
    } else {
      a = x1;
      x1 = x2;
      c1 = c2;
      x2 = a + g * (b - a);
      c2 = cost(std::exp(x2));
    }
  }
  if (best == 0 || best == steps) {
    return MakeError(ErrorCode::kDegenerate,
                     "the focal length is outside the plausible range (the chart's homographies "
                     "do not agree with the robot's rotations)");
  }
  return std::exp(0.5 * (a + b));
}

Result<Rigid> HandEyePaper(const std::vector<Motion>& motions) {
  if (motions.size() != 2) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the paper's hand-eye formulas take exactly two motions");
  }
  Eigen::Vector3d d[2], s[2];
  for (int i = 0; i < 2; ++i) {
    const Eigen::Vector3d kc = UnitAxis(motions[static_cast<size_t>(i)].camera_b_from_camera_a.R);
    const Eigen::Vector3d kg = UnitAxis(motions[static_cast<size_t>(i)].robot_b_from_robot_a.R);
    d[i] = kc - kg;
    s[i] = kc + kg;
  }
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  const Eigen::Vector3d cross = d[0].cross(d[1]);
  if (cross.norm() > 1e-12) {
    // Equation (10): axis from the cross product of the axis differences,
    // angle as the sum of the two half-angle atan terms.
    const Eigen::Vector3d k = cross.normalized();
    double theta = 0;
    for (int i = 0; i < 2; ++i) {
      const Eigen::Vector3d ks = k.cross(s[i]);
      const double sign = d[i].dot(ks) >= 0 ? 1.0 : -1.0;
      theta += sign * std::atan2(d[i].norm(), ks.norm());
    }
    R = Eigen::AngleAxisd(theta, k).toRotationMatrix();
  }
  // Equation (11) by least squares, shared with the general form.
  Eigen::MatrixXd A(6, 3);
  Eigen::VectorXd b(6);
  for (int i = 0; i < 2; ++i) {
    const auto& mi = motions[static_cast<size_t>(i)];
    A.block<3, 3>(3 * i, 0) = mi.camera_b_from_camera_a.R - Eigen::Matrix3d::Identity();
    b.segment<3>(3 * i) = R * mi.robot_b_from_robot_a.t - mi.camera_b_from_camera_a.t;
  }
  return Rigid{R, A.jacobiSvd(Eigen::ComputeThinU | Eigen::ComputeThinV).solve(b)};
}

Result<Rigid> HandEyeLeastSquares(const std::vector<Motion>& motions) {
  if (motions.size() < 2) {
    return MakeError(ErrorCode::kDegenerate, "hand-eye calibration needs at least two motions");
  }
  // Rotation (Park and Martin 1994): alpha_i = R alpha'_i for the rotation
  // vectors of camera and robot motions; the best R is Kabsch's.
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (const auto& m : motions) {
    H += VectorFromRotation(m.robot_b_from_robot_a.R) *
         VectorFromRotation(m.camera_b_from_camera_a.R).transpose();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();

  // Translation: equation (11), (R_c - I) t = R t_g - t_c, over all motions.
  const auto rows = static_cast<Eigen::Index>(3 * motions.size());
  Eigen::MatrixXd A(rows, 3);
  Eigen::VectorXd b(rows);
  for (size_t i = 0; i < motions.size(); ++i) {
    const auto r = static_cast<Eigen::Index>(3 * i);
    A.block<3, 3>(r, 0) = motions[i].camera_b_from_camera_a.R - Eigen::Matrix3d::Identity();
    b.segment<3>(r) = R * motions[i].robot_b_from_robot_a.t - motions[i].camera_b_from_camera_a.t;
  }
  return Rigid{R, A.jacobiSvd(Eigen::ComputeThinU | Eigen::ComputeThinV).solve(b)};
}

namespace {

// The robot's motions between consecutive views, refused where one barely
// rotates or all turn about (nearly) one axis; a warning where all are small.
Result<std::vector<Motion>> RobotMotions(const Problem& problem,
                                         std::vector<std::string>* warnings) {
  const size_t n = problem.views.size();
  std::vector<Motion> motions(n - 1);
  double largest_motion = 0;
  for (size_t k = 1; k < n; ++k) {
    motions[k - 1].robot_b_from_robot_a =
        problem.views[k].base_from_robot.Inverse() * problem.views[k - 1].base_from_robot;
    const double angle = RotationAngle(motions[k - 1].robot_b_from_robot_a.R);
    largest_motion = std::max(largest_motion, angle);
    if (angle < DegToRad(0.05)) {
      return MakeError(ErrorCode::kDegenerate,
                       "the robot barely rotated between views " + std::to_string(k - 1) + " and " +
                           std::to_string(k) + " (" + std::to_string(RadToDeg(angle)) +
                           " degrees); each motion must rotate the head");
    }
  }
  double widest_axes = 0;
  for (size_t a = 0; a < motions.size(); ++a) {
    for (size_t b = a + 1; b < motions.size(); ++b) {
      const double c = std::abs(UnitAxis(motions[a].robot_b_from_robot_a.R)
                                    .dot(UnitAxis(motions[b].robot_b_from_robot_a.R)));
      widest_axes = std::max(widest_axes, std::acos(std::min(c, 1.0)));
    }
  }
  if (widest_axes < DegToRad(2.0)) {
    return MakeError(ErrorCode::kDegenerate,
                     "the robot's rotation axes are (nearly) parallel; camera_from_robot needs "
                     "motions about two different axes (for example tilt, then pan)");
  }
  if (largest_motion < DegToRad(3.0)) {
    warnings->push_back(
        "the robot's motions are smaller than 3 degrees: camera_from_robot's translation is "
        "poorly determined");
  }
  return motions;
}

// Non-coplanar chart: equation (9) per view, the intrinsics averaged.
Status EstimateFromSpatialChart(const Problem& problem, InitialEstimate* out) {
  const size_t n = problem.views.size();
  Intrinsics mean;
  for (size_t k = 0; k < n; ++k) {
    auto est = EstimateViewLinear(problem.views[k].world, problem.views[k].image);
    if (!est) return est.error().With("view " + std::to_string(k));
    mean.ku += est->intrinsics.ku / static_cast<double>(n);
    mean.kv += est->intrinsics.kv / static_cast<double>(n);
    mean.u0 += est->intrinsics.u0 / static_cast<double>(n);
    mean.v0 += est->intrinsics.v0 / static_cast<double>(n);
    out->per_view_camera_from_world.push_back(est->camera_from_world);
  }
  out->intrinsics = mean;
  return {};
}

// Planar chart: homographies, principal point at the image centre, square
// pixels, focal length from the robot's rotation angles.
Status EstimateFromPlanarChart(const Problem& problem,
                               const std::vector<Eigen::Vector3d>& all_world,
                               InitialEstimate* out) {
  const size_t n = problem.views.size();
  const Rigid plane_from_world = PlaneFromWorld(all_world);
  std::vector<Eigen::Matrix3d> H(n), robot_R(n);
  for (size_t k = 0; k < n; ++k) {
    std::vector<Eigen::Vector2d> plane;
    for (const auto& p : problem.views[k].world) plane.push_back((plane_from_world * p).head<2>());
    auto h = EstimateHomography(plane, problem.views[k].image);
    if (!h) return h.error().With("view " + std::to_string(k));
    H[k] = *h;
    robot_R[k] = problem.views[k].base_from_robot.R;
  }
  const Eigen::Vector2d pp(0.5 * (problem.image_size.width - 1),
                           0.5 * (problem.image_size.height - 1));
  auto f = EstimateFocalFromRotations(H, robot_R, pp);
  if (!f) return f.error();
  out->intrinsics.ku = out->intrinsics.kv = *f;
  out->intrinsics.u0 = pp.x();
  out->intrinsics.v0 = pp.y();
  Eigen::Matrix3d K;
  K << *f, 0, pp.x(), 0, *f, pp.y(), 0, 0, 1;
  for (size_t k = 0; k < n; ++k) {
    out->per_view_camera_from_world.push_back(PoseFromHomography(H[k], K) * plane_from_world);
  }
  return {};
}

// camera_from_robot from the motions (their camera sides filled in from the
// views' poses): least squares, or with two motions the paper's equation
// (10) where it reprojects better.
Result<Rigid> EstimateCameraFromRobot(const Problem& problem, const InitialEstimate& estimate,
                                      std::vector<Motion>* motions_io) {
  std::vector<Motion>& motions = *motions_io;
  for (size_t k = 1; k < problem.views.size(); ++k) {
    motions[k - 1].camera_b_from_camera_a = estimate.per_view_camera_from_world[k] *
                                            estimate.per_view_camera_from_world[k - 1].Inverse();
  }
  auto X = HandEyeLeastSquares(motions);
  if (!X || motions.size() != 2) return X;
  // Equation (10)'s axis is the cross product of the axis differences
  // kc - kg, which vanish as camera_from_robot's rotation does: for a camera
  // mounted square to the head (R near the identity, the usual mount) the
  // axis is then the noise's, and the angle, from the two atan terms, may
  // come out tens of degrees wrong (with the chart at 1.6 m, 63 degrees in 1
  // of 300 noisy runs, where LM then ends in a false minimum). Park and
  // Martin's rotation has no such singularity: the start is whichever of the
  // two reprojects better.
  auto paper = HandEyePaper(motions);
  if (!paper) return paper.error();
  auto rms = [&](const Rigid& camera_from_robot) {
    return Rms({estimate.intrinsics, camera_from_robot, estimate.camera_from_world, {}}, problem);
  };
  return rms(*paper) <= rms(*X) ? *paper : *X;
}

}  // namespace

// Named steps: the views' data, the robot's motions, the intrinsics and each
// view's pose from the chart, then camera_from_robot.
Result<InitialEstimate> EstimateInitial(const Problem& problem) {
  const size_t n = problem.views.size();
  if (n < 3) {
    return MakeError(
        ErrorCode::kDegenerate,
        "the calibration needs at least 3 views (two motions); this has " + std::to_string(n));
  }
  std::vector<Eigen::Vector3d> all_world;
  for (size_t k = 0; k < n; ++k) {
    if (auto st = CheckViewData(problem.views[k], k); !st) return st.error();
    all_world.insert(all_world.end(), problem.views[k].world.begin(), problem.views[k].world.end());
  }
  InitialEstimate out;
  auto motions = RobotMotions(problem, &out.warnings);
  if (!motions) return motions.error();
  const Status views = Flatness(all_world) > 1e-3
                           ? EstimateFromSpatialChart(problem, &out)
                           : EstimateFromPlanarChart(problem, all_world, &out);
  if (!views) return views.error();
  out.camera_from_world = out.per_view_camera_from_world[0];
  auto X = EstimateCameraFromRobot(problem, out, &*motions);
  if (!X) return X.error();
  out.camera_from_robot = *X;
  return out;
}

}  // namespace pthead::calib
