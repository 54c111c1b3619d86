#include "pthead/calib/planning.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>

#include "pthead/calib/camera_model.h"
#include "pthead/calib/closed_form.h"
#include "pthead/names.h"

namespace pthead::calib {

namespace {

// The chart's outline in the world frame: the corners of the points'
// bounding rectangle, a chessboard's grown by its outer squares.
std::vector<Eigen::Vector3d> Outline(const Chart& chart) {
  const std::vector<Eigen::Vector3d> points = chart.WorldPoints();
  if (points.empty()) return {};
  Eigen::Vector3d lo = points[0], hi = points[0];
  for (const Eigen::Vector3d& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const double grow = chart.type == Chart::Type::kChessboard ? chart.square_size_m : 0.0;
  lo.head<2>().array() -= grow;
  hi.head<2>().array() += grow;
  return {{lo.x(), lo.y(), 0}, {hi.x(), lo.y(), 0}, {hi.x(), hi.y(), 0}, {lo.x(), hi.y(), 0}};
}

// How far `p` lies inside the image: its least distance to an edge
// (negative outside).
double Inside(const Eigen::Vector2d& p, ImageSize image_size) {
  return std::min({p.x(), p.y(), image_size.width - p.x(), image_size.height - p.y()});
}

// The problem of noise-free views of the chart at `angles` (view 0 first),
// and the estimate with its camera_from_world at view 0 of them.
struct Synthetic {
  Problem problem;
  Calibration at;
};

Synthetic SyntheticViews(const PointingModel& model, const Chart& chart,
                         const std::vector<PanTilt>& angles) {
  const Calibration& c = model.calibration;
  const Rigid base_from_world = BaseFromWorld(model, c);
  Synthetic out;
  out.at = c;
  const std::vector<Eigen::Vector3d> world = chart.WorldPoints();
  for (size_t k = 0; k < angles.size(); ++k) {
    const Rigid camera_from_world = BaseFromCamera(c, angles[k]).Inverse() * base_from_world;
    if (k == 0) out.at.camera_from_world = camera_from_world;
    View v;
    v.pan_tilt = angles[k];
    v.base_from_robot = BaseFromRobot(angles[k].pan_rad, angles[k].tilt_rad);
    v.world = world;
    for (const Eigen::Vector3d& w : world) {
      v.image.push_back(Project(c.intrinsics, camera_from_world * w));
    }
    out.problem.views.push_back(std::move(v));
  }
  return out;
}

// A plan's objective over the parameters `names`: trace(W C), with
// C = (information + prior)^-1.
class Cost {
 public:
  Cost(const std::vector<std::string>& names, Objective objective) {
    const auto n = static_cast<Eigen::Index>(names.size());
    prior_.resize(n);
    const bool intrinsics = objective != Objective::kHandEye;
    const bool hand_eye = objective != Objective::kIntrinsics;
    for (Eigen::Index i = 0; i < n; ++i) {
      const std::string& name = names[static_cast<size_t>(i)];
      const bool pixels = name == "ku" || name == "kv" || name == "u0" || name == "v0";
      // A faint prior on every parameter (1 / sigma^2, for 1 px of image
      // noise), so that views which do not yet determine everything still
      // compare: what they leave undetermined costs its prior variance.
      // 1000 px, 1 rad, 1 m.
      prior_(i) = pixels || name == "skew" ? 1e-6 : 1.0;
      // The objective's weight: 1 / unit^2, in px, mm and mrad.
      double weight = 0;
      if (intrinsics && pixels) weight = 1.0;
      if (hand_eye && name.rfind("camera_from_robot.", 0) == 0) weight = 1e6;
      if (weight != 0) {
        weighed_.push_back(i);
        weights_.push_back(weight);
      }
    }
  }

  // With its rows and columns scaled to a unit diagonal, the matrix is
  // L L^T, and C_jj = d_j^2 |L^-1 e_j|^2, needed only where W weighs.
  double operator()(const Eigen::MatrixXd& information) const {
    I_ = information;
    return OfScratch();
  }
  // Of scale (a + b), with no allocation once sized: the greedy choice
  // tries thousands of these.
  double operator()(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, double scale) const {
    I_.noalias() = scale * (a + b);
    return OfScratch();
  }

 private:
  double OfScratch() const {
    I_.diagonal() += prior_;
    d_ = I_.diagonal().cwiseSqrt().cwiseInverse();
    I_ = d_.asDiagonal() * I_ * d_.asDiagonal();
    llt_.compute(I_);
    const auto columns = static_cast<Eigen::Index>(weighed_.size());
    E_.setZero(I_.rows(), columns);
    for (Eigen::Index c = 0; c < columns; ++c) E_(weighed_[static_cast<size_t>(c)], c) = 1;
    llt_.matrixL().solveInPlace(E_);
    double cost = 0;
    for (Eigen::Index c = 0; c < columns; ++c) {
      const Eigen::Index j = weighed_[static_cast<size_t>(c)];
      cost += weights_[static_cast<size_t>(c)] * d_(j) * d_(j) * E_.col(c).squaredNorm();
    }
    return cost;
  }

 private:
  Eigen::VectorXd prior_;
  std::vector<Eigen::Index> weighed_;  // the parameters W weighs
  std::vector<double> weights_;        // and their weights
  // Scratch, reused from call to call.
  mutable Eigen::MatrixXd I_, E_;
  mutable Eigen::VectorXd d_;
  mutable Eigen::LLT<Eigen::MatrixXd> llt_;
};

}  // namespace

double LegSeconds(const PanTilt& from, const PanTilt& to, const RunTiming& t) {
  auto move = [&](const PanTilt& a, const PanTilt& b) {
    return std::max(MoveSeconds(std::abs(b.pan_rad - a.pan_rad), t.pan),
                    MoveSeconds(std::abs(b.tilt_rad - a.tilt_rad), t.tilt));
  };
  if (t.approach_rad <= 0) return move(from, to);
  const bool pan_down = to.pan_rad < from.pan_rad;
  const bool tilt_down = to.tilt_rad < from.tilt_rad;
  if (!pan_down && !tilt_down) return move(from, to);
  const PanTilt below{pan_down ? to.pan_rad - t.approach_rad : to.pan_rad,
                      tilt_down ? to.tilt_rad - t.approach_rad : to.tilt_rad};
  return move(from, below) + move(below, to);
}

namespace {

// `tour` with `added` where it lengthens the run least (view 0 stays first).
std::vector<PanTilt> CheapestInsertion(const std::vector<PanTilt>& tour, const PanTilt& added,
                                       const RunTiming& timing) {
  std::vector<PanTilt> best, tried = tour;
  double least = std::numeric_limits<double>::infinity();
  for (size_t i = 1; i <= tour.size(); ++i) {
    tried.insert(tried.begin() + static_cast<std::ptrdiff_t>(i), added);
    if (const double s = RunSeconds(tried, timing); s < least) {
      least = s;
      best = tried;
    }
    tried.erase(tried.begin() + static_cast<std::ptrdiff_t>(i));
  }
  return best;
}

}  // namespace

AxisDynamics AxisDynamicsOfSteps(double steps_per_s, double steps_per_s2, double step_deg) {
  return {DegToRad(steps_per_s * step_deg), DegToRad(steps_per_s2 * step_deg)};
}

double MoveSeconds(double distance_rad, const AxisDynamics& axis) {
  const double d = std::abs(distance_rad);
  if (d == 0) return 0;
  const double v = axis.speed_rad_s, a = axis.accel_rad_s2;
  // Reaches cruise speed after v/a seconds and v^2/(2a) radians, each way.
  if (d >= v * v / a) return d / v + v / a;
  return 2 * std::sqrt(d / a);
}

double FrameNoise::At(int frames) const {
  return std::sqrt(fresh_px * fresh_px / std::max(1, frames) + repeating_px * repeating_px);
}

double FramesSeconds(const RunTiming& timing) {
  if (timing.frames <= 0) return 0;
  const double first = timing.first_frame_s > 0 ? timing.first_frame_s : timing.frame_s;
  return first + (timing.frames - 1) * timing.frame_s;
}

double RunSeconds(const std::vector<PanTilt>& angles, const RunTiming& timing) {
  if (angles.empty()) return 0;
  const double still = timing.settle_s, frames = FramesSeconds(timing);
  double s = frames;  // view 0: where the head is, approached from below when asked
  if (timing.approach_rad > 0) {
    s += 2 * std::max(MoveSeconds(timing.approach_rad, timing.pan),
                      MoveSeconds(timing.approach_rad, timing.tilt)) +
         still;
  }
  for (size_t k = 1; k < angles.size(); ++k) {
    s += LegSeconds(angles[k - 1], angles[k], timing) + still + frames;
  }
  return s + std::max(LegSeconds(angles.back(), angles.front(), timing),
                      timing.finish_s_per_view * static_cast<double>(angles.size()));
}

std::vector<PanTilt> OrderForTime(std::vector<PanTilt> angles, const RunTiming& timing) {
  if (angles.size() < 3) return angles;
  // Nearest neighbour from view 0.
  for (size_t k = 1; k + 1 < angles.size(); ++k) {
    size_t best = k;
    for (size_t i = k + 1; i < angles.size(); ++i) {
      if (LegSeconds(angles[k - 1], angles[i], timing) <
          LegSeconds(angles[k - 1], angles[best], timing)) {
        best = i;
      }
    }
    std::swap(angles[k], angles[best]);
  }
  // 2-opt on views 1..: reverse a stretch while that shortens the run (the
  // legs are not symmetric with an approach, so each try is timed whole).
  double seconds = RunSeconds(angles, timing);
  for (bool better = true; better;) {
    better = false;
    for (size_t i = 1; i + 1 < angles.size(); ++i) {
      for (size_t j = i + 1; j < angles.size(); ++j) {
        std::reverse(angles.begin() + static_cast<std::ptrdiff_t>(i),
                     angles.begin() + static_cast<std::ptrdiff_t>(j) + 1);
        const double tried = RunSeconds(angles, timing);
        if (tried < seconds - 1e-9) {
          seconds = tried;
          better = true;
        } else {
          std::reverse(angles.begin() + static_cast<std::ptrdiff_t>(i),
                       angles.begin() + static_cast<std::ptrdiff_t>(j) + 1);
        }
      }
    }
  }
  return angles;
}

Result<double> ChartMarginPx(const Chart& chart, const std::vector<Eigen::Vector2d>& corners,
                             ImageSize image_size) {
  const std::vector<Eigen::Vector3d> world = chart.WorldPoints();
  if (chart.type != Chart::Type::kChessboard || corners.size() != world.size()) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the margin is measured on a chessboard's corners, all of them");
  }
  std::vector<Eigen::Vector2d> plane;
  for (const Eigen::Vector3d& w : world) plane.push_back(w.head<2>());
  auto H = EstimateHomography(plane, corners);
  if (!H) return H.error();
  double margin = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector3d& w : Outline(chart)) {
    const Eigen::Vector3d p = *H * Eigen::Vector3d(w.x(), w.y(), 1);
    if (!(p.z() > 0)) return -std::numeric_limits<double>::infinity();
    margin = std::min(margin, Inside(p.hnormalized(), image_size));
  }
  return margin;
}

namespace {

// Whether a pose of the head sees the whole chart (PosesSeeingTheChart):
// square enough to the optical axis, its outline inside the image by the
// margin and, with margin_sigmas, by that many of its predicted errors.
class ChartVisibility {
 public:
  ChartVisibility(const PointingModel& model, std::vector<Eigen::Vector3d> outline,
                  ImageSize image_size, const ViewConstraints& constraints)
      : model_(model),
        base_from_world_(BaseFromWorld(model, model.calibration)),
        outline_(std::move(outline)),
        image_size_(image_size),
        constraints_(constraints),
        margin_(constraints.margin *
                static_cast<double>(std::min(image_size.width, image_size.height))),
        min_cos_(std::cos(DegToRad(constraints.max_obliquity_deg))) {
    if (constraints.margin_sigmas > 0) {
      for (Moved& m : MovedAlongTheCovariance(model)) {
        const Rigid plus = BaseFromWorld(model, m.plus), minus = BaseFromWorld(model, m.minus);
        moved_.push_back({std::move(m), plus, minus});
      }
    }
  }

  [[nodiscard]] bool Sees(const PanTilt& at) const {
    const Calibration& c = model_.calibration;
    const Rigid camera_from_world = BaseFromCamera(c, at).Inverse() * base_from_world_;
    // The chart's normal against the optical axis.
    if (std::abs(camera_from_world.R(2, 2)) < min_cos_) return false;
    std::array<Eigen::Vector2d, 4> pixels;
    if (!OutlineIn(c, camera_from_world, &pixels)) return false;
    // The least distance of the outline to the image's edge.
    double inside = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector2d& p : pixels) inside = std::min(inside, Inside(p, image_size_));
    if (!(inside >= margin_)) return false;
    return moved_.empty() || inside >= margin_ + constraints_.margin_sigmas * OutlineError(at);
  }

 private:
  // The outline's pixels by calibration `k` at `camera_from_world`; false
  // where a point is not in front of the camera.
  bool OutlineIn(const Calibration& k, const Rigid& camera_from_world,
                 std::array<Eigen::Vector2d, 4>* pixels) const {
    for (size_t i = 0; i < 4; ++i) {
      const Eigen::Vector3d x = camera_from_world * outline_[i];
      if (!(x.z() > 0)) return false;
      (*pixels)[i] = Project(k.intrinsics, x);
    }
    return true;
  }

  // The largest predicted error (radial RMS, px) of the outline's points at
  // `at`; infinite where a moved model puts one behind the camera. Where the
  // outline is imaged is only as sure as the estimate: its Jacobian at a
  // pose by central differences, as Predict's (pointing.h), each moved
  // model with its base_from_world.
  [[nodiscard]] double OutlineError(const PanTilt& at) const {
    const auto n = static_cast<Eigen::Index>(moved_.size());
    std::array<Eigen::MatrixXd, 4> J;
    for (Eigen::MatrixXd& j : J) j.resize(2, n);
    std::array<Eigen::Vector2d, 4> plus, minus;
    for (Eigen::Index i = 0; i < n; ++i) {
      const Differences& d = moved_[static_cast<size_t>(i)];
      const Calibration &p = d.moved.plus, &m = d.moved.minus;
      if (!OutlineIn(p, BaseFromCamera(p, at).Inverse() * d.plus_base_from_world, &plus) ||
          !OutlineIn(m, BaseFromCamera(m, at).Inverse() * d.minus_base_from_world, &minus)) {
        return std::numeric_limits<double>::infinity();
      }
      for (size_t k = 0; k < 4; ++k) J[k].col(i) = (plus[k] - minus[k]) / d.moved.step;
    }
    double worst = 0;
    for (const Eigen::MatrixXd& j : J) {
      worst = std::max(worst, (j * model_.covariance.matrix * j.transpose()).trace());
    }
    return std::sqrt(worst);
  }

  struct Differences {
    Moved moved;
    Rigid plus_base_from_world, minus_base_from_world;
  };
  const PointingModel& model_;
  const Rigid base_from_world_;
  const std::vector<Eigen::Vector3d> outline_;
  const ImageSize image_size_;
  const ViewConstraints& constraints_;
  const double margin_, min_cos_;
  std::vector<Differences> moved_;
};

}  // namespace

Result<std::vector<PanTilt>> PosesSeeingTheChart(const PointingModel& model, const Chart& chart,
                                                 ImageSize image_size, const PanTiltRange& range,
                                                 const ViewConstraints& constraints,
                                                 std::optional<PanTilt> through) {
  if (!(constraints.grid_deg > 0)) {
    return MakeError(ErrorCode::kInvalidArgument, "the grid of poses must be positive");
  }
  std::vector<Eigen::Vector3d> outline = Outline(chart);
  if (outline.size() != 4) return MakeError(ErrorCode::kInvalidArgument, "the chart has no points");
  const ChartVisibility visibility(model, std::move(outline), image_size, constraints);
  std::vector<PanTilt> out;
  const double step = DegToRad(constraints.grid_deg);
  // The grid's first point at or above `lo` on the line through `at`.
  auto first = [&](double lo, double at) {
    return at - std::floor((at - lo) / step + 1e-9) * step;
  };
  const double pan0 = through ? first(range.pan_min, through->pan_rad) : range.pan_min;
  const double tilt0 = through ? first(range.tilt_min, through->tilt_rad) : range.tilt_min;
  for (double pan = pan0; pan <= range.pan_max + 1e-12; pan += step) {
    for (double tilt = tilt0; tilt <= range.tilt_max + 1e-12; tilt += step) {
      if (visibility.Sees({pan, tilt})) out.push_back({pan, tilt});
    }
  }
  return out;
}

namespace {
constexpr Named<Objective> kObjectives[] = {{Objective::kBalanced, "balanced"},
                                            {Objective::kHandEye, "hand_eye"},
                                            {Objective::kIntrinsics, "intrinsics"}};
}  // namespace

std::string_view ToString(Objective objective) { return NameOf(kObjectives, objective); }

std::optional<Objective> ParseObjective(std::string_view name) {
  return ValueNamed(kObjectives, name);
}

std::string ObjectiveNames() { return NamesOf(kObjectives, NameList::kQuotedOr); }

Result<Uncertainty> PredictUncertainty(const PointingModel& model, const Chart& chart,
                                       const std::vector<PanTilt>& angles, double image_sigma_px,
                                       const SolveOptions& options) {
  const Synthetic s = SyntheticViews(model, chart, angles);
  Calibration at = s.at;
  at.kinematics.model = options.kinematics;
  return UncertaintyAt(s.problem, at, options, image_sigma_px);
}

Result<PlanCandidates> FindCandidates(const PointingModel& model, const Chart& chart,
                                      ImageSize image_size, const PlanRequest& request) {
  // The grid through the start: runs from different starts see the chart
  // at different sub-pixel offsets, so that the detector's repeatable error
  // at a pose is not the same in all of them.
  auto seeing = PosesSeeingTheChart(model, chart, image_size, request.range, request.constraints,
                                    request.start);
  if (!seeing) return seeing.error();
  // The start, then the poses that see the chart but for the start itself.
  PlanCandidates out;
  out.poses = {request.start};
  for (const PanTilt& p : *seeing) {
    if (DistanceDeg(p, request.start) > 0.5 * request.constraints.grid_deg) {
      out.poses.push_back(p);
    }
  }
  const Synthetic s = SyntheticViews(model, chart, out.poses);
  Calibration at = s.at;
  at.kinematics.model = request.solve.kinematics;
  auto info = InformationAt(s.problem, at, request.solve);
  if (!info) return info.error();
  out.information = std::move(*info);
  return out;
}

Result<MotionPlan> PlanViews(const PointingModel& model, const Chart& chart, ImageSize image_size,
                             const PlanRequest& request) {
  auto candidates = FindCandidates(model, chart, image_size, request);
  if (!candidates) return candidates.error();
  return PlanViews(model, chart, *candidates, request);
}

namespace {

// A plan as the greedy choice makes it: the views in visiting order, the
// cost it leaves, the frames a view.
struct Greedy {
  std::vector<PanTilt> angles;
  double cost = std::numeric_limits<double>::infinity();
  int frames = 1;
};

// Greedy: each step adds the candidate that leaves the least cost.
// With a time bound the views are kept in visiting order as they come:
// each candidate is timed inserted where it costs least (cheap enough to
// try for every candidate), and each pick reordered for time when that
// is shorter still, so the plan never exceeds the bound. Each pick also
// leaves time for the views still to come, at the least a view can add
// (a move of one grid step, the settle and its frames), so that the far
// views that reduce the cost most do not use up the time of the others.
class GreedyPicker {
 public:
  GreedyPicker(const PlanCandidates& candidates, const PlanRequest& request)
      : all_(candidates.poses),
        info_(candidates.information),
        cost_of_(info_.names, request.objective),
        request_(request),
        timed_(request.timing && request.max_seconds),
        grid_(DegToRad(request.constraints.grid_deg)) {}

  [[nodiscard]] bool timed() const { return timed_; }

  // `views` views of `frames` frames each, timed by `timing` (when the plan
  // is bounded), each view's information `scale` times its one frame's;
  // none where nothing improves the plan or nothing fits the time.
  [[nodiscard]] std::optional<Greedy> Pick(int views, int frames,
                                           const std::optional<RunTiming>& timing,
                                           double scale) const {
    const double least_view_s =
        timed_ ? std::min(MoveSeconds(grid_, timing->pan), MoveSeconds(grid_, timing->tilt)) +
                     timing->settle_s + FramesSeconds(*timing)
               : 0;
    Greedy g;
    g.angles = {request_.start};
    g.frames = frames;
    Eigen::MatrixXd sum = info_.per_view[0];
    std::vector<bool> taken(all_.size(), false);
    taken[0] = true;
    auto too_long = [&](const PanTilt& added) {
      if (!timed_) return false;
      const auto still_to_come =
          static_cast<double>(views) - static_cast<double>(g.angles.size()) - 1;
      return RunSeconds(CheapestInsertion(g.angles, added, *timing), *timing) +
                 still_to_come * least_view_s >
             *request_.max_seconds;
    };
    while (static_cast<int>(g.angles.size()) < views) {
      double best = std::numeric_limits<double>::infinity();
      size_t pick = 0;
      for (size_t i = 1; i < all_.size(); ++i) {
        if (taken[i]) continue;
        const double cost = cost_of_(sum, info_.per_view[i], scale);
        if (cost < best && !too_long(all_[i])) {
          best = cost;
          pick = i;
        }
      }
      if (pick == 0) return std::nullopt;  // nothing improves the plan, or nothing fits
      taken[pick] = true;
      sum += info_.per_view[pick];
      g.cost = best;
      Visit(all_[pick], timing, &g.angles);
    }
    return g;
  }

 private:
  // Adds a view to the visiting order: where it costs least in time (and the
  // whole reordered where that is shorter still), or at the end untimed.
  void Visit(const PanTilt& view, const std::optional<RunTiming>& timing,
             std::vector<PanTilt>* angles) const {
    if (!timed_) {
      angles->push_back(view);
      return;
    }
    *angles = CheapestInsertion(*angles, view, *timing);
    std::vector<PanTilt> reordered = OrderForTime(*angles, *timing);
    if (RunSeconds(reordered, *timing) < RunSeconds(*angles, *timing))
      *angles = std::move(reordered);
  }

  const std::vector<PanTilt>& all_;
  const ViewInformation& info_;
  const Cost cost_of_;
  const PlanRequest& request_;
  const bool timed_;
  const double grid_;
};

// Within a time bound, fewer views spread wide may beat more views kept
// near, and fewer views of more frames each (a frame costs a frame period,
// a view a move and a settle) more views of one: the plan is the best that
// fits, of 3 to `views` views and, with frame_noise (`choose_frames`), of 1
// to max_frames frames a view. Over the views the cost falls, then rises
// (too many views crowd each other into the time, too few leave the
// parameters less well seen), and the best number of views falls as the
// frames a view rise: after the first number of frames, each next starts
// from the last one's best and goes down while that lowers the cost.
std::optional<Greedy> BestPlan(const GreedyPicker& picker, const PlanRequest& request,
                               bool choose_frames) {
  const int fixed_frames = request.timing ? request.timing->frames : 1;
  const int frames_from = choose_frames ? 1 : fixed_frames;
  const int frames_to = choose_frames ? std::max(1, request.max_frames) : fixed_frames;
  const int fewest = picker.timed() ? std::min(3, request.views) : request.views;
  std::optional<Greedy> chosen;
  int best_views = request.views;  // of the last number of frames
  for (int f = frames_from; f <= frames_to; ++f) {
    std::optional<RunTiming> timing = request.timing;
    if (timing) timing->frames = f;
    // Costs compare at one frame's noise: information in units of its 1 / sigma^2.
    const double scale =
        choose_frames ? std::pow(request.frame_noise->At(1) / request.frame_noise->At(f), 2) : 1.0;
    const bool walk = f > frames_from;
    std::optional<double> last, least;  // this many frames': the views before's, the best
    const int from = walk ? best_views : request.views;
    for (int n = from; n >= fewest; --n) {
      std::optional<Greedy> g = picker.Pick(n, f, timing, scale);
      if (!g) continue;
      if (walk && last && g->cost >= *last) break;
      last = g->cost;
      if (!least || g->cost < *least) {
        least = g->cost;
        best_views = n;
      }
      if (!chosen || g->cost < chosen->cost) chosen = std::move(g);
    }
  }
  return chosen;
}

}  // namespace

// Named steps: the greedy picks (GreedyPicker) at each number of views and
// frames (BestPlan), then the chosen plan's time and predicted sigmas.
Result<MotionPlan> PlanViews(const PointingModel& model, const Chart& chart,
                             const PlanCandidates& candidates, const PlanRequest& request) {
  if (request.views < 2) return MakeError(ErrorCode::kInvalidArgument, "plan at least 2 views");
  const std::vector<PanTilt>& all = candidates.poses;
  if (static_cast<int>(all.size()) < request.views) {
    return MakeError(ErrorCode::kNotFound,
                     "only " + std::to_string(all.size() - 1) +
                         " poses within the limits keep the whole chart in view: plan " +
                         std::to_string(all.size()) + " views or fewer, or move the chart");
  }
  const GreedyPicker picker(candidates, request);
  const bool timed = picker.timed();
  const bool choose_frames = timed && request.frame_noise;
  std::optional<Greedy> chosen = BestPlan(picker, request, choose_frames);
  if (!chosen && timed) {
    char seconds[32];
    std::snprintf(seconds, sizeof seconds, "%g", *request.max_seconds);
    return MakeError(ErrorCode::kInvalidArgument,
                     std::string("max_seconds ") + seconds +
                         " is too short for the 3 views a calibration needs");
  }
  if (!chosen) return MakeError(ErrorCode::kDegenerate, "no view improves the plan");
  MotionPlan plan;
  plan.angles = std::move(chosen->angles);
  plan.frames = chosen->frames;
  plan.image_sigma_px =
      choose_frames ? request.frame_noise->At(plan.frames) : request.image_sigma_px;
  if (std::optional<RunTiming> timing = request.timing) {
    timing->frames = plan.frames;
    if (!timed) plan.angles = OrderForTime(plan.angles, *timing);
    plan.seconds = RunSeconds(plan.angles, *timing);
  }
  auto predicted =
      PredictUncertainty(model, chart, plan.angles, plan.image_sigma_px, request.solve);
  if (!predicted) return predicted.error();
  plan.predicted = *predicted;
  return plan;
}

}  // namespace pthead::calib
