#include "pthead/calib/scene.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "pthead/calib/detect.h"
#include "pthead/calib/kinematics.h"
#include "pthead/image/file.h"

namespace pthead::calib {

namespace {

std::string Percent(double share) {
  char text[32];
  std::snprintf(text, sizeof text, "%.0f%%", 100 * share);
  return text;
}

// The share of a 4 x 3 grid of cells over the image that hold a feature.
double CellsShare(const ViewFeatures& f, ImageSize size) {
  constexpr int kCols = 4, kRows = 3;
  std::array<bool, kCols * kRows> hit{};
  for (const Eigen::Vector2d& p : f.points) {
    const int c = std::clamp(static_cast<int>(p.x() * kCols / size.width), 0, kCols - 1);
    const int r = std::clamp(static_cast<int>(p.y() * kRows / size.height), 0, kRows - 1);
    hit[static_cast<size_t>(r * kCols + c)] = true;
  }
  return static_cast<double>(std::count(hit.begin(), hit.end(), true)) / (kCols * kRows);
}

// Of (up to) 400 matches sampled evenly over the pairs, the share that
// would pass the ratio test without the guide: the match nearer than
// `ratio` times the second view's nearest other feature (its twin). A
// repetitive texture's features all have twins: only the guide tells them
// apart, and a guide off by a period matches them wrong.
double DistinctShare(const std::vector<ViewFeatures>& views,
                     const std::vector<std::pair<int, int>>& pairs,
                     const std::vector<std::vector<FeatureMatch>>& matches, double ratio) {
  size_t total = 0;
  for (const auto& m : matches) total += m.size();
  if (total == 0) return 0;
  const size_t every = std::max<size_t>(1, total / 400);
  size_t index = 0, sampled = 0, distinct = 0;
  for (size_t p = 0; p < pairs.size(); ++p) {
    const cv::Mat& da = views[static_cast<size_t>(pairs[p].first)].descriptors;
    const cv::Mat& db = views[static_cast<size_t>(pairs[p].second)].descriptors;
    for (const FeatureMatch& m : matches[p]) {
      if (index++ % every != 0) continue;
      const cv::Mat b = db.row(m.b);
      const double d = cv::norm(da.row(m.a), b);
      double twin = std::numeric_limits<double>::infinity();
      for (int j = 0; j < db.rows; ++j) {
        if (j != m.b) twin = std::min(twin, cv::norm(db.row(j), b));
      }
      ++sampled;
      distinct += d < ratio * twin;
    }
  }
  return static_cast<double>(distinct) / static_cast<double>(sampled);
}

Rigid CameraFromBase(const Rigid& camera_from_robot, const PanTilt& a) {
  return camera_from_robot * BaseFromRobot(a.pan_rad, a.tilt_rad).Inverse();
}

}  // namespace

Status CheckSceneFeatures(const ViewFeatures& f, int view, ImageSize size, const SceneOptions& o) {
  const auto n = static_cast<int>(f.points.size());
  const double cells = CellsShare(f, size);
  if (n >= o.min_features && cells >= o.min_cells_share) return {};
  return MakeError(ErrorCode::kDegenerate,
                   "view " + std::to_string(view) + " has " + std::to_string(n) +
                       " features, over " + Percent(cells) + " of the image, and at least " +
                       std::to_string(o.min_features) + " spread over " +
                       Percent(o.min_cells_share) +
                       " of it are needed: point the head at a textured, static scene");
}

Result<std::vector<ViewFeatures>> SceneFeatures(const std::vector<cv::Mat>& images,
                                                const SceneOptions& o, ImageSize size) {
  std::vector<ViewFeatures> out;
  for (size_t k = 0; k < images.size(); ++k) {
    auto f = DetectFeatures(images[k], o.features);
    if (!f) return f.error().With("view " + std::to_string(k));
    if (Status s = CheckSceneFeatures(*f, static_cast<int>(k), size, o); !s) return s.error();
    out.push_back(std::move(*f));
  }
  return out;
}

MatchedScene SceneTracks(const std::vector<ViewFeatures>& views, const std::vector<PanTilt>& angles,
                         ImageSize size, const SceneOptions& o) {
  const Intrinsics& k = o.solve.start;
  const Eigen::Vector2d centre(size.width / 2.0, size.height / 2.0);
  auto inside = [&](const Eigen::Vector2d& p) {
    return p.allFinite() && p.x() >= 0 && p.y() >= 0 && p.x() < size.width && p.y() < size.height;
  };
  std::vector<std::pair<int, int>> pairs;
  std::vector<std::vector<FeatureMatch>> matches;
  const auto n = static_cast<int>(views.size());
  // Each view's camera rotation from the base, from its angles (computed once).
  std::vector<Eigen::Matrix3d> camera_from_base;
  for (const PanTilt& pt : angles) {
    camera_from_base.push_back(CameraFromBase(o.solve.camera_from_robot, pt).R);
  }
  auto b_from_a = [&](int a, int b) -> Eigen::Matrix3d {
    return camera_from_base[static_cast<size_t>(b)] *
           camera_from_base[static_cast<size_t>(a)].transpose();
  };
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      const Eigen::Matrix3d R = b_from_a(a, b);
      // Overlapping: each view's centre inside the other's image.
      if (!inside(RotatedPixel(k, R, centre)) || !inside(RotatedPixel(k, R.transpose(), centre))) {
        continue;
      }
      pairs.emplace_back(a, b);
      matches.push_back(MatchFeatures(
          views[static_cast<size_t>(a)], views[static_cast<size_t>(b)],
          [&](const Eigen::Vector2d& q) { return RotatedPixel(k, R, q); }, o.features));
    }
  }
  MatchedScene out;
  SceneProblem& problem = out.problem;
  problem.image_size = size;
  problem.angles = angles;
  out.distinct_share = DistinctShare(views, pairs, matches, o.features.ratio);
  auto guide = [&](int a, int b, const Eigen::Vector2d& q) {
    return RotatedPixel(k, b_from_a(a, b), q);
  };
  for (const Track& t : RefineTracks(views, JoinTracks(views, pairs, matches), guide, o.features)) {
    std::vector<SceneObservation> track;
    for (const auto& s : t.seen) track.push_back({s.view, s.pixel});
    problem.tracks.push_back(std::move(track));
  }
  return out;
}

Result<SceneCalibration> CalibrateScene(const std::vector<cv::Mat>& images,
                                        const std::vector<PanTilt>& angles, const SceneOptions& o) {
  if (images.size() != angles.size() || images.size() < 3) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "a scene calibration needs 3 views or more, each with its angles");
  }
  const ImageSize size{images[0].cols, images[0].rows};
  auto features = SceneFeatures(images, o, size);
  if (!features) return features.error();
  return CalibrateScene(*features, angles, size, o);
}

Result<SceneCalibration> CalibrateScene(const std::vector<ViewFeatures>& features,
                                        const std::vector<PanTilt>& angles, ImageSize size,
                                        const SceneOptions& o) {
  if (features.size() != angles.size() || features.size() < 3) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "a scene calibration needs 3 views or more, each with its angles");
  }
  SceneCalibration out;
  out.views = static_cast<int>(features.size());
  out.fewest_features = o.features.max_features;
  double sum = 0;
  for (const ViewFeatures& f : features) {
    sum += static_cast<double>(f.points.size());
    out.fewest_features = std::min(out.fewest_features, static_cast<int>(f.points.size()));
  }
  out.features_per_view = sum / out.views;
  const MatchedScene matched = SceneTracks(features, angles, size, o);
  const SceneProblem& problem = matched.problem;
  out.tracks = static_cast<int>(problem.tracks.size());
  out.distinct_share = matched.distinct_share;
  if (out.tracks < o.min_tracks || out.distinct_share < o.min_distinct_share) {
    return MakeError(ErrorCode::kDegenerate,
                     std::to_string(out.tracks) + " scene points were matched between views (of " +
                         std::to_string(static_cast<int>(out.features_per_view)) +
                         " features a view), " + Percent(out.distinct_share) +
                         " of them unlike any other feature; at least " +
                         std::to_string(o.min_tracks) + " and " + Percent(o.min_distinct_share) +
                         " are needed: a repetitive texture (tiles, a printed pattern) cannot "
                         "be told apart; point the head at a varied, static scene");
  }
  auto solved = SolveScene(problem, o.solve);
  if (!solved) return solved.error();
  out.solution = std::move(*solved);
  out.offset_m = o.solve.offset_m;
  // The tracks dropped as misfits count as outliers.
  const int observations =
      std::max(1, out.solution.observations + out.solution.misfit_observations);
  out.inlier_share = static_cast<double>(out.solution.inliers) / observations;
  if (1 - out.inlier_share > o.max_outlier_share) {
    return MakeError(ErrorCode::kDegenerate,
                     Percent(1 - out.inlier_share) +
                         " of the matches moved between views, and at most " +
                         Percent(o.max_outlier_share) +
                         " may: is something in the scene moving? Calibrate on a static scene");
  }
  return out;
}

double StillShare(const ViewFeatures& before, const ViewFeatures& after,
                  const FeatureOptions& options) {
  if (before.points.empty()) return 0;
  const std::vector<FeatureMatch> matches = MatchFeatures(
      before, after, [](const Eigen::Vector2d& q) { return q; }, options);
  if (matches.empty()) return 0;
  // Less the median shift: a head that came back to the pose from the
  // other side stands a backlash away, and moves the whole image.
  std::vector<double> dx, dy;
  for (const FeatureMatch& m : matches) {
    const Eigen::Vector2d d =
        after.points[static_cast<size_t>(m.b)] - before.points[static_cast<size_t>(m.a)];
    dx.push_back(d.x());
    dy.push_back(d.y());
  }
  auto median = [](std::vector<double> v) {
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    return v[v.size() / 2];
  };
  const Eigen::Vector2d shift(median(dx), median(dy));
  size_t still = 0;
  for (size_t i = 0; i < dx.size(); ++i)
    still += (Eigen::Vector2d(dx[i], dy[i]) - shift).norm() <= 1.0;
  return static_cast<double>(still) / static_cast<double>(before.points.size());
}

Result<SceneCalibration> CalibrateSceneSession(const Session& session,
                                               const std::filesystem::path& folder,
                                               std::int64_t max_image_pixels) {
  if (session.target != Session::Target::kScene || !session.scene_start) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "not a scene's session: it needs \"target\": \"scene\" and scene.start");
  }
  std::vector<cv::Mat> images;
  for (const SessionView& v : session.views) {
    auto image = image::ReadImage(folder / v.image, max_image_pixels);
    if (!image) return image.error();
    images.push_back(ToGrey8(*image));
  }
  const Session::SceneStart& start = *session.scene_start;
  SceneOptions o;
  o.solve.start = start.intrinsics;
  o.solve.camera_from_robot = start.camera_from_robot;
  o.solve.offset_m = start.offset_m;
  o.solve.encoder_sigma_rad = DegToRad(start.encoder_sigma_deg);
  o.solve.kinematics = start.kinematics;
  auto out = CalibrateScene(images, SceneAngles(session), o);
  if (out) out->offset_from = start.offset_from;
  return out;
}

}  // namespace pthead::calib
