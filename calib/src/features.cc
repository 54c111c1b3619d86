#include "pthead/calib/features.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/features2d.hpp>

namespace pthead::calib {

namespace {

// Keypoints closer than this are one point's.
constexpr float kTwinPx = 0.5F;

}  // namespace

Result<ViewFeatures> DetectFeatures(const cv::Mat& image, const FeatureOptions& o) {
  if (image.empty()) return MakeError(ErrorCode::kInvalidArgument, "the image is empty");
  cv::Mat grey = image;
  if (grey.channels() != 1) return MakeError(ErrorCode::kInvalidArgument, "give a grey image");
  if (grey.depth() == CV_16U) grey.convertTo(grey, CV_8U, 1.0 / 257);
  if (grey.depth() != CV_8U) {
    return MakeError(ErrorCode::kInvalidArgument, "give an 8- or 16-bit grey image");
  }
  // OpenCV's SIFT doubles the image for its first octave by a linear
  // interpolation that puts every keypoint a quarter of a pixel right and
  // down of where it is (opencv/opencv#23123): 4.8 added a precise doubling;
  // before it, the quarter is taken off here.
#if CV_VERSION_MAJOR > 4 || (CV_VERSION_MAJOR == 4 && CV_VERSION_MINOR >= 8)
  auto sift = cv::SIFT::create(0, 3, 0.04, 10, 1.6, true);
  constexpr double kShiftPx = 0;
#else
  auto sift = cv::SIFT::create();
  constexpr double kShiftPx = 0.25;
#endif
  std::vector<cv::KeyPoint> all;
  sift->detect(grey, all);
  // The strongest of each cell, so that the features spread over the image.
  const int cells = std::max(1, o.grid_cols * o.grid_rows);
  const auto per_cell = static_cast<size_t>(std::max(1, o.max_features / cells));
  std::vector<std::vector<cv::KeyPoint>> cell(static_cast<size_t>(cells));
  for (const cv::KeyPoint& k : all) {
    const int cx = std::clamp(
        static_cast<int>(k.pt.x * static_cast<float>(o.grid_cols) / static_cast<float>(grey.cols)),
        0, o.grid_cols - 1);
    const int cy = std::clamp(
        static_cast<int>(k.pt.y * static_cast<float>(o.grid_rows) / static_cast<float>(grey.rows)),
        0, o.grid_rows - 1);
    cell[static_cast<size_t>(cy * o.grid_cols + cx)].push_back(k);
  }
  // SIFT gives a point two or more keypoints where its gradients have two
  // strong orientations: one position, one error. Kept twice, its error
  // would count twice, and the sigmas would come out too small; the
  // strongest is kept.
  std::vector<cv::KeyPoint> kept;
  for (std::vector<cv::KeyPoint>& c : cell) {
    std::sort(c.begin(), c.end(),
              [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response > b.response; });
    const size_t first = kept.size();
    for (const cv::KeyPoint& k : c) {
      if (kept.size() - first >= per_cell) break;
      const bool twin = std::any_of(
          kept.begin() + static_cast<long>(first), kept.end(),
          [&](const cv::KeyPoint& other) { return cv::norm(other.pt - k.pt) < kTwinPx; });
      if (!twin) kept.push_back(k);
    }
  }
  ViewFeatures out;
  sift->compute(grey, kept, out.descriptors);
  for (const cv::KeyPoint& k : kept) out.points.emplace_back(k.pt.x - kShiftPx, k.pt.y - kShiftPx);
  return out;
}

Eigen::Vector2d RotatedPixel(const Intrinsics& k, const Eigen::Matrix3d& second_from_first,
                             const Eigen::Vector2d& q) {
  const Eigen::Vector2d xy = Unproject(k, q);
  const Eigen::Vector3d r = second_from_first * Eigen::Vector3d(xy.x(), xy.y(), 1);
  if (!(r.z() > 0)) return Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  return Project(k, r);
}

std::vector<FeatureMatch> MatchFeatures(
    const ViewFeatures& first, const ViewFeatures& second,
    const std::function<Eigen::Vector2d(const Eigen::Vector2d&)>& b_from_a,
    const FeatureOptions& o) {
  // The second view's features in cells as wide as the guide's radius.
  const double cell = std::max(1.0, o.guide_radius_px);
  std::map<std::pair<long, long>, std::vector<int>> grid;
  for (size_t j = 0; j < second.points.size(); ++j) {
    grid[{std::lround(std::floor(second.points[j].x() / cell)),
          std::lround(std::floor(second.points[j].y() / cell))}]
        .push_back(static_cast<int>(j));
  }
  // Each first-view feature's best candidate within the radius, by its
  // descriptor, kept when clearly better than the next (the ratio test).
  std::map<int, std::pair<int, double>> best_for_b;  // b -> (a, distance)
  for (size_t i = 0; i < first.points.size(); ++i) {
    const Eigen::Vector2d p = b_from_a(first.points[i]);
    if (!p.allFinite()) continue;
    const long cx = std::lround(std::floor(p.x() / cell));
    const long cy = std::lround(std::floor(p.y() / cell));
    double d1 = std::numeric_limits<double>::infinity(), d2 = d1;
    int j1 = -1;
    const cv::Mat da = first.descriptors.row(static_cast<int>(i));
    for (long y = cy - 1; y <= cy + 1; ++y) {
      for (long x = cx - 1; x <= cx + 1; ++x) {
        const auto it = grid.find({x, y});
        if (it == grid.end()) continue;
        for (int j : it->second) {
          if ((second.points[static_cast<size_t>(j)] - p).norm() > o.guide_radius_px) continue;
          const double d = cv::norm(da, second.descriptors.row(j), cv::NORM_L2);
          if (d < d1) {
            d2 = d1;
            d1 = d;
            j1 = j;
          } else if (d < d2) {
            d2 = d;
          }
        }
      }
    }
    if (j1 < 0 || !(d1 < o.ratio * d2)) continue;
    auto [it, fresh] = best_for_b.try_emplace(j1, static_cast<int>(i), d1);
    if (!fresh && d1 < it->second.second) it->second = {static_cast<int>(i), d1};
  }
  std::vector<FeatureMatch> matches;
  for (const auto& [b, a] : best_for_b) matches.push_back({a.first, b});
  if (matches.size() < 8) return matches;
  // The gate: a homography fitted robustly, with a tolerance for parallax.
  std::vector<cv::Point2f> src, dst;
  for (const FeatureMatch& m : matches) {
    const Eigen::Vector2d& a = first.points[static_cast<size_t>(m.a)];
    const Eigen::Vector2d& b = second.points[static_cast<size_t>(m.b)];
    src.emplace_back(static_cast<float>(a.x()), static_cast<float>(a.y()));
    dst.emplace_back(static_cast<float>(b.x()), static_cast<float>(b.y()));
  }
  std::vector<unsigned char> inlier;
  cv::findHomography(src, dst, cv::RANSAC, o.gate_px, inlier, 2000, 0.999);
  std::vector<FeatureMatch> kept;
  for (size_t k = 0; k < matches.size(); ++k) {
    if (k < inlier.size() && inlier[k]) kept.push_back(matches[k]);
  }
  return kept;
}

std::vector<Track> JoinTracks(const std::vector<ViewFeatures>& views,
                              const std::vector<std::pair<int, int>>& pairs,
                              const std::vector<std::vector<FeatureMatch>>& matches) {
  // Union-find over every view's features, numbered one view after another.
  std::vector<size_t> first_of(views.size() + 1, 0);
  for (size_t v = 0; v < views.size(); ++v) first_of[v + 1] = first_of[v] + views[v].points.size();
  std::vector<size_t> parent(first_of.back());
  std::iota(parent.begin(), parent.end(), size_t{0});
  auto root = [&](size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (size_t k = 0; k < pairs.size() && k < matches.size(); ++k) {
    const auto va = static_cast<size_t>(pairs[k].first), vb = static_cast<size_t>(pairs[k].second);
    for (const FeatureMatch& m : matches[k]) {
      const size_t a = root(first_of[va] + static_cast<size_t>(m.a));
      const size_t b = root(first_of[vb] + static_cast<size_t>(m.b));
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  }
  std::map<size_t, Track> by_root;
  for (size_t v = 0; v < views.size(); ++v) {
    for (size_t i = 0; i < views[v].points.size(); ++i) {
      by_root[root(first_of[v] + i)].seen.push_back({static_cast<int>(v), views[v].points[i]});
    }
  }
  std::vector<Track> out;
  for (auto& entry : by_root) {
    Track& track = entry.second;
    if (track.seen.size() < 2) continue;  // a feature no other view matched
    bool twice = false;
    for (size_t k = 1; k < track.seen.size(); ++k) {
      twice = twice || track.seen[k].view == track.seen[k - 1].view;
    }
    if (!twice) out.push_back(std::move(track));
  }
  return out;
}

}  // namespace pthead::calib
