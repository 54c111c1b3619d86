#include "pthead/calib/compare.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include "pthead/calib/pointing.h"
#include "pthead/calib/rigid.h"

namespace pthead::calib {

namespace {

constexpr PanTilt kHome{0, 0};

// A difference stacked over its grid (2 rows a point), as a function of the
// two calibrations.
using Stacked = std::function<Result<Eigen::VectorXd>(const Calibration&, const Calibration&)>;

// d stacked / d parameter of one calibration's covariance, by central
// differences of a tenth of a sigma each way: the differences are linear
// over several sigmas, and the larger step keeps rounding out of S's
// smaller eigenvalues. `first` says which of the two is moved.
Result<Eigen::MatrixXd> JacobianAlong(const Stacked& f, const Solution& a, const Solution& b,
                                      bool first, Eigen::Index size) {
  const Solution& moved = first ? a : b;
  const std::vector<Moved> along =
      MovedAlongTheCovariance(moved.calibration, moved.stddev.covariance, 0.1);
  Eigen::MatrixXd J(size, static_cast<Eigen::Index>(along.size()));
  for (Eigen::Index i = 0; i < J.cols(); ++i) {
    const Moved& m = along[static_cast<size_t>(i)];
    auto fp = first ? f(m.plus, b.calibration) : f(a.calibration, m.plus);
    auto fm = first ? f(m.minus, b.calibration) : f(a.calibration, m.minus);
    if (!fp) return fp.error();
    if (!fm) return fm.error();
    J.col(i) = (*fp - *fm) / m.step;
  }
  return J;
}

// The whitened factor sqrt(d^T S^+ d / rank): over S's eigenvectors of
// eigenvalues above 1e-7 of the largest. What no parameter moves lies
// below (the rotation fitted out, rounding): a difference there is not
// whitened by a prediction of it.
void Whiten(const Eigen::VectorXd& d, const Eigen::MatrixXd& S, Difference& out) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(S);
  const Eigen::VectorXd& values = eigen.eigenvalues();
  const double largest = values.maxCoeff();
  double chi2 = 0;
  int rank = 0;
  for (Eigen::Index k = 0; k < values.size(); ++k) {
    if (!(values(k) > 1e-7 * largest)) continue;
    const double along = eigen.eigenvectors().col(k).dot(d);
    chi2 += along * along / values(k);
    ++rank;
  }
  out.dof = rank;
  out.factor = rank > 0 ? std::sqrt(chi2 / rank) : 0;
}

// The sizes, per point and overall, of d and of S's prediction.
Difference Sizes(int cols, int rows, const Eigen::VectorXd& d, const Eigen::MatrixXd& S) {
  Difference out;
  out.cols = cols;
  out.rows = rows;
  const Eigen::Index n = d.size() / 2;
  for (Eigen::Index i = 0; i < n; ++i) {
    out.difference.push_back(d.segment<2>(2 * i).norm());
    out.predicted.push_back(std::sqrt(std::max(S(2 * i, 2 * i) + S(2 * i + 1, 2 * i + 1), 0.0)));
    out.max = std::max(out.max, out.difference.back());
  }
  out.rms = std::sqrt(d.squaredNorm() / static_cast<double>(n));
  out.predicted_rms = std::sqrt(std::max(S.trace(), 0.0) / static_cast<double>(n));
  Whiten(d, S, out);
  return out;
}

// A difference stacked over its grid, and its Jacobians in each
// calibration's covariance parameters.
struct Part {
  Eigen::VectorXd d;
  Eigen::MatrixXd ja, jb;
};

Result<Part> PartOf(const Stacked& f, const Solution& a, const Solution& b) {
  auto d = f(a.calibration, b.calibration);
  if (!d) return d.error();
  auto ja = JacobianAlong(f, a, b, true, d->size());
  if (!ja) return ja.error();
  auto jb = JacobianAlong(f, a, b, false, d->size());
  if (!jb) return jb.error();
  return Part{std::move(*d), std::move(*ja), std::move(*jb)};
}

// The covariance the two calibrations predict for a part's difference,
// being independent.
Eigen::MatrixXd PredictedOf(const Part& p, const Solution& a, const Solution& b) {
  return p.ja * a.stddev.covariance.matrix * p.ja.transpose() +
         p.jb * b.stddev.covariance.matrix * p.jb.transpose();
}

// Points fixed to the base, at range_m along the rays of `pixels` by `a`
// with the head at home.
std::vector<Eigen::Vector3d> PointsOf(const Calibration& a,
                                      const std::vector<Eigen::Vector2d>& pixels, double range_m) {
  std::vector<Eigen::Vector3d> out;
  const Rigid base_from_camera = BaseFromCamera(a, kHome);
  for (const Eigen::Vector2d& q : pixels) {
    const Eigen::Vector2d xy = Unproject(a.intrinsics, q);
    out.push_back(base_from_camera * (range_m * Eigen::Vector3d(xy.x(), xy.y(), 1.0)));
  }
  return out;
}

// B's pixels of A's points less the pixels A has them at, B's camera turned
// by `rotation` (a rotation vector in its frame).
Eigen::VectorXd Raw(const Calibration& a, const Calibration& b,
                    const std::vector<Eigen::Vector2d>& pixels, double range_m,
                    const Eigen::Vector3d& rotation) {
  const std::vector<Eigen::Vector3d> points = PointsOf(a, pixels, range_m);
  const Rigid camera_from_base = BaseFromCamera(b, kHome).Inverse();
  const Eigen::Matrix3d turn = RotationFromVector(rotation);
  Eigen::VectorXd d(2 * static_cast<Eigen::Index>(pixels.size()));
  for (size_t i = 0; i < pixels.size(); ++i) {
    d.segment<2>(2 * static_cast<Eigen::Index>(i)) =
        Project(b.intrinsics, turn * (camera_from_base * points[i])) - pixels[i];
  }
  return d;
}

// d Raw / d rotation, by central differences.
Eigen::MatrixXd RotationJacobian(const Calibration& a, const Calibration& b,
                                 const std::vector<Eigen::Vector2d>& pixels, double range_m,
                                 const Eigen::Vector3d& rotation) {
  constexpr double kH = 1e-6;
  Eigen::MatrixXd G(2 * static_cast<Eigen::Index>(pixels.size()), 3);
  for (int k = 0; k < 3; ++k) {
    Eigen::Vector3d step = Eigen::Vector3d::Zero();
    step(k) = kH;
    G.col(k) = (Raw(a, b, pixels, range_m, rotation + step) -
                Raw(a, b, pixels, range_m, rotation - step)) /
               (2 * kH);
  }
  return G;
}

// The projection part: the rotation fitted by Gauss-Newton, and the
// difference left; its prediction through the same fit, linearised
// (P = I - G (G^T G)^-1 G^T takes out what a rotation explains).
Result<Part> ProjectionPart(const Solution& a, const Solution& b, ImageSize size,
                            const CompareOptions& o, Eigen::Vector3d& rotation) {
  const std::vector<Eigen::Vector2d> pixels = CellCentres(size, o.cols, o.rows);
  const Calibration& ca = a.calibration;
  const Calibration& cb = b.calibration;
  rotation.setZero();
  for (int iteration = 0; iteration < 10; ++iteration) {
    const Eigen::MatrixXd G = RotationJacobian(ca, cb, pixels, o.range_m, rotation);
    const Eigen::Vector3d step =
        (G.transpose() * G).ldlt().solve(-G.transpose() * Raw(ca, cb, pixels, o.range_m, rotation));
    rotation += step;
    if (step.norm() < 1e-14) break;
  }
  const Eigen::MatrixXd G = RotationJacobian(ca, cb, pixels, o.range_m, rotation);
  const Eigen::Index n = G.rows();
  const Eigen::MatrixXd P =
      Eigen::MatrixXd::Identity(n, n) - G * (G.transpose() * G).ldlt().solve(G.transpose());
  const Eigen::Vector3d fitted = rotation;
  const Stacked f = [&](const Calibration& x, const Calibration& y) -> Result<Eigen::VectorXd> {
    return Eigen::VectorXd(Raw(x, y, pixels, o.range_m, fitted));
  };
  auto raw = PartOf(f, a, b);
  if (!raw) return raw.error();
  return Part{P * raw->d, P * raw->ja, P * raw->jb};
}

// The pointing part: the angles B aims at A's points, less A's (degrees).
Result<Part> PointingPart(const Solution& a, const Solution& b, const CompareOptions& o) {
  QualityOptions span;
  span.pan_min_deg = o.pan_min_deg;
  span.pan_max_deg = o.pan_max_deg;
  span.tilt_min_deg = o.tilt_min_deg;
  span.tilt_max_deg = o.tilt_max_deg;
  const std::vector<PanTilt> grid = PanTiltGrid(span, o.pan_cols, o.tilt_rows);
  const Stacked f = [&](const Calibration& x, const Calibration& y) -> Result<Eigen::VectorXd> {
    Eigen::VectorXd d(2 * static_cast<Eigen::Index>(grid.size()));
    for (size_t i = 0; i < grid.size(); ++i) {
      const Eigen::Vector2d axis = Unproject(x.intrinsics, {x.intrinsics.u0, x.intrinsics.v0});
      const Eigen::Vector3d point =
          BaseFromCamera(x, grid[i]) * (o.range_m * Eigen::Vector3d(axis.x(), axis.y(), 1.0));
      auto aim = AimAt(y, point);
      if (!aim) {
        return MakeError(ErrorCode::kDegenerate,
                         "the second calibration cannot aim at a point the first images at its "
                         "principal point (" +
                             aim.error().message + ")");
      }
      // Turns, not angles: a pan of 180 degrees is one of -180.
      auto turn = [](double rad) { return RadToDeg(std::remainder(rad, 2 * kPi)); };
      d.segment<2>(2 * static_cast<Eigen::Index>(i)) = Eigen::Vector2d(
          turn(aim->pan_rad - grid[i].pan_rad), turn(aim->tilt_rad - grid[i].tilt_rad));
    }
    return d;
  };
  return PartOf(f, a, b);
}

std::string Figure(double v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.3g", v);
  return text;
}

std::string Sentence(const std::string& what, const Difference& d, const char* units,
                     double max_factor) {
  std::string s = what + " differ by " + Figure(d.rms) + " " + units + " RMS (at most " +
                  Figure(d.max) + "), where their sigmas predict " + Figure(d.predicted_rms) +
                  ": a factor of " + Figure(d.factor);
  if (d.factor > max_factor) {
    s += ", more than " + Figure(max_factor) + ": one of them is wrong";
  }
  return s;
}

}  // namespace

Result<Comparison> CompareCalibrations(const Solution& a, const Solution& b, ImageSize size,
                                       const CompareOptions& o) {
  if (!a.has_stddev || a.stddev.covariance.empty() || !b.has_stddev ||
      b.stddev.covariance.empty()) {
    return MakeError(ErrorCode::kDegenerate,
                     std::string("the ") + (a.has_stddev ? "second" : "first") +
                         " calibration has no covariance, so no difference can be predicted; "
                         "solve it again with its sigmas");
  }
  if (!(o.range_m > 0) || o.cols < 1 || o.rows < 1 || o.pan_cols < 1 || o.tilt_rows < 1) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the comparison needs a positive range and at least one grid point");
  }
  if (size.width <= 0 || size.height <= 0) {
    return MakeError(ErrorCode::kInvalidArgument, "the image size is not known");
  }
  Comparison out;
  out.options = o;
  out.range_m = o.range_m;
  out.max_factor = o.max_factor;
  Eigen::Vector3d rotation;
  auto projection = ProjectionPart(a, b, size, o, rotation);
  if (!projection) return projection.error();
  out.projection = Sizes(o.cols, o.rows, projection->d, PredictedOf(*projection, a, b));
  out.fitted_rotation_deg = rotation * (180.0 / kPi);
  auto pointing = PointingPart(a, b, o);
  if (!pointing) return pointing.error();
  out.pointing = Sizes(o.pan_cols, o.tilt_rows, pointing->d, PredictedOf(*pointing, a, b));
  // Both whitened together: they share the parameters they come from.
  const Eigen::Index np = projection->d.size(), nq = pointing->d.size();
  Part joint{Eigen::VectorXd(np + nq), Eigen::MatrixXd(np + nq, projection->ja.cols()),
             Eigen::MatrixXd(np + nq, projection->jb.cols())};
  joint.d << projection->d, pointing->d;
  joint.ja << projection->ja, pointing->ja;
  joint.jb << projection->jb, pointing->jb;
  Difference both;
  Whiten(joint.d, PredictedOf(joint, a, b), both);
  out.factor = both.factor;
  out.dof = both.dof;
  out.consistent = out.factor <= o.max_factor && out.projection.factor <= o.max_factor &&
                   out.pointing.factor <= o.max_factor;
  out.reasons.push_back(Sentence("their projections of a point at " + Figure(o.range_m) + " m",
                                 out.projection, "px", o.max_factor));
  out.reasons.push_back(Sentence("the angles they aim with", out.pointing, "deg", o.max_factor));
  out.reasons.push_back("together, a factor of " + Figure(out.factor) + " over " +
                        std::to_string(out.dof) +
                        " degrees of freedom: " + (out.consistent ? "consistent" : "inconsistent"));
  return out;
}

Result<Comparison> CompareCalibrations(const CalibrationFile& a, const CalibrationFile& b,
                                       const CompareOptions& options) {
  const ImageSize sa = a.image_size, sb = b.image_size;
  if (sa.width != sb.width || sa.height != sb.height) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the calibrations are of images of different sizes (" +
                         std::to_string(sa.width) + "x" + std::to_string(sa.height) + " and " +
                         std::to_string(sb.width) + "x" + std::to_string(sb.height) +
                         "): they are not of one camera at one setting");
  }
  return CompareCalibrations(a.solution, b.solution, sa, options);
}

Result<Comparison> CompareHalves(const Problem& problem, const SolveOptions& options,
                                 const CompareOptions& compare) {
  if (problem.views.size() < 6) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "halves are compared for 6 views or more, so that each half has 3");
  }
  Problem halves[2] = {{problem.image_size, {}}, {problem.image_size, {}}};
  for (size_t k = 0; k < problem.views.size(); ++k) halves[k % 2].views.push_back(problem.views[k]);
  SolveOptions apart = options;
  apart.check_pose_fit = false;  // their calibrations are compared, not checked
  Solution solved[2];
  for (int h = 0; h < 2; ++h) {
    auto s = Solve(halves[h], apart);
    const char* which = h == 0 ? "the even views (0, 2, ...)" : "the odd views (1, 3, ...)";
    if (!s) return s.error().With(std::string(which) + " alone do not solve");
    solved[h] = std::move(*s);
  }
  return CompareCalibrations(solved[0], solved[1], problem.image_size, compare);
}

void WithHalves(const Comparison& halves, Quality* q) {
  if (halves.consistent) return;
  // Usable at best: a right calibration's halves disagree now and then (a
  // few in a hundred on rendered images), so this alone does not make it
  // poor; a head or camera that moved during the run usually misfits too.
  if (q->verdict == "good") q->verdict = "usable";
  q->reasons.push_back(
      "its halves (the even and the odd views, solved apart) disagree by a "
      "factor of " +
      Figure(halves.factor) +
      " against their sigmas: the head or the camera moved during the run, or "
      "the model does not fit it");
}

nlohmann::json HalvesToJson(const Result<Comparison>& halves) {
  if (!halves) {
    return {{"verdict", "not compared"}, {"reasons", {halves.error().message}}};
  }
  nlohmann::json out = ToJson(*halves);
  for (const char* part : {"projection", "pointing"}) {
    out[part].erase("difference");
    out[part].erase("predicted");
  }
  out["views"] = "even and odd";
  return out;
}

CompareOptions CompareOptionsOf(const QualityOptions& q) {
  CompareOptions o;
  o.range_m = q.range_m;
  o.pan_min_deg = q.pan_min_deg;
  o.pan_max_deg = q.pan_max_deg;
  o.tilt_min_deg = q.tilt_min_deg;
  o.tilt_max_deg = q.tilt_max_deg;
  return o;
}

CompareOptions CompareOptionsOf(const CalibrationFile& file) {
  return CompareOptionsOf(QualityOptionsOf(file.quality));
}

nlohmann::json ToJson(const Comparison& c) {
  auto part = [](const Difference& d, const char* units) {
    return nlohmann::json{{"units", units},
                          {"cols", d.cols},
                          {"rows", d.rows},
                          {"difference", d.difference},
                          {"predicted", d.predicted},
                          {"rms", d.rms},
                          {"predicted_rms", d.predicted_rms},
                          {"max", d.max},
                          {"factor", d.factor},
                          {"dof", d.dof}};
  };
  return {{"range_m", c.range_m},
          {"pan_deg", {c.options.pan_min_deg, c.options.pan_max_deg}},
          {"tilt_deg", {c.options.tilt_min_deg, c.options.tilt_max_deg}},
          {"projection", part(c.projection, "px")},
          {"fitted_rotation_deg",
           {c.fitted_rotation_deg.x(), c.fitted_rotation_deg.y(), c.fitted_rotation_deg.z()}},
          {"pointing", part(c.pointing, "deg")},
          {"factor", c.factor},
          {"dof", c.dof},
          {"max_factor", c.max_factor},
          {"consistent", c.consistent},
          {"verdict", c.consistent ? "consistent" : "inconsistent"},
          {"reasons", c.reasons}};
}

}  // namespace pthead::calib
