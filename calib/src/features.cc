#include "pthead/calib/features.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/features2d.hpp>
#include <optional>

namespace pthead::calib {

namespace {

// Keypoints closer than this are one point's.
constexpr float kTwinPx = 0.5F;

// Gauss-Newton's iterations registering a patch, and the step below which
// it has converged.
constexpr int kRefineIterations = 20;
constexpr double kConvergedPx = 1e-3;

// The anchor's patch: (2r + 1)^2 pixels of `image` (8-bit) around the
// whole pixel `centre`, each less their mean (CV_32F); empty when it is not
// inside the image or has no texture.
cv::Mat AnchorPatch(const cv::Mat& image, const cv::Point& centre, int r) {
  const cv::Rect box(centre.x - r, centre.y - r, 2 * r + 1, 2 * r + 1);
  if ((box & cv::Rect(0, 0, image.cols, image.rows)) != box) return {};
  cv::Mat patch;
  image(box).convertTo(patch, CV_32F);
  patch -= cv::mean(patch);
  if (cv::norm(patch) < 1e-3 * patch.rows) return {};
  return patch;
}

// Keys' cubic convolution kernel (a = -0.5) and its derivative at t.
double Keys(double t) {
  t = std::abs(t);
  if (t <= 1) return (1.5 * t - 2.5) * t * t + 1;
  if (t < 2) return ((-0.5 * t + 2.5) * t - 4) * t + 2;
  return 0;
}
double KeysSlope(double t) {
  const double sign = t < 0 ? -1 : 1;
  t = std::abs(t);
  if (t <= 1) return sign * (4.5 * t - 5) * t;
  if (t < 2) return sign * ((-1.5 * t + 5) * t - 4);
  return 0;
}

// `image` (8-bit) bicubically interpolated at (x, y), and its gradient,
// at the exact position (OpenCV's warps round it to 1/32 of a pixel, which
// is more than the error sought here). The caller keeps (x, y) two pixels
// inside the image.
double Sample(const cv::Mat& image, double x, double y, Eigen::Vector2d* gradient) {
  const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
  std::array<double, 4> wx{}, wy{}, dx{}, dy{};
  for (int k = 0; k < 4; ++k) {
    wx[static_cast<size_t>(k)] = Keys(x - (ix - 1 + k));
    dx[static_cast<size_t>(k)] = KeysSlope(x - (ix - 1 + k));
    wy[static_cast<size_t>(k)] = Keys(y - (iy - 1 + k));
    dy[static_cast<size_t>(k)] = KeysSlope(y - (iy - 1 + k));
  }
  double value = 0, gx = 0, gy = 0;
  for (int j = 0; j < 4; ++j) {
    const std::uint8_t* row = image.ptr<std::uint8_t>(iy - 1 + j) + (ix - 1);
    double along = 0, slope = 0;
    for (int i = 0; i < 4; ++i) {
      along += wx[static_cast<size_t>(i)] * row[i];
      slope += dx[static_cast<size_t>(i)] * row[i];
    }
    value += wy[static_cast<size_t>(j)] * along;
    gx += wy[static_cast<size_t>(j)] * slope;
    gy += dy[static_cast<size_t>(j)] * along;
  }
  *gradient = {gx, gy};
  return value;
}

// Where in `image` (8-bit) the anchor's `patch` is, from `p` on: Lucas
// and Kanade's registration, with a gain and an offset of brightness. The
// patch's pixels, row by row, are `warp` from the anchor's feature (at p).
// Its position, or nothing when it leaves the image, does not converge, or
// correlates less than `min_correlation`.
std::optional<Eigen::Vector2d> Register(const cv::Mat& image, const cv::Mat& patch,
                                        const std::vector<Eigen::Vector2d>& warp, Eigen::Vector2d p,
                                        double min_correlation) {
  const int r = patch.rows / 2;
  // The patch's farthest pixels' reach from p, to keep every sample inside.
  Eigen::Vector2d reach = Eigen::Vector2d::Zero();
  for (const Eigen::Vector2d& w : warp) reach = reach.cwiseMax(w.cwiseAbs());
  double gain = 1, offset = 0;
  std::vector<double> values(static_cast<size_t>(patch.total()));
  bool converged = false;
  for (int it = 0; it < kRefineIterations && !converged; ++it) {
    if ((p - reach).minCoeff() < 2 || p.x() + reach.x() > image.cols - 3 ||
        p.y() + reach.y() > image.rows - 3) {
      return std::nullopt;
    }
    Eigen::Matrix4d H = Eigen::Matrix4d::Zero();
    Eigen::Vector4d g = Eigen::Vector4d::Zero();
    size_t n = 0;
    for (int v = -r; v <= r; ++v) {
      const float* tmpl = patch.ptr<float>(v + r);
      for (int u = -r; u <= r; ++u, ++n) {
        const Eigen::Vector2d q = p + warp[n];
        Eigen::Vector2d grad;
        const double value = Sample(image, q.x(), q.y(), &grad);
        values[n] = value;
        const Eigen::Vector4d j(gain * grad.x(), gain * grad.y(), value, 1);
        H += j * j.transpose();
        g += j * (gain * value + offset - tmpl[u + r]);
      }
    }
    const Eigen::Vector4d step = H.ldlt().solve(-g);
    if (!step.allFinite()) return std::nullopt;
    p += step.head<2>();
    gain += step[2];
    offset += step[3];
    converged = step.head<2>().norm() < kConvergedPx;
  }
  if (!converged) return std::nullopt;
  // The normalised correlation of the last samples with the patch.
  const cv::Mat sampled = cv::Mat(patch.rows, patch.cols, CV_64F, values.data()).clone();
  cv::Mat centred = sampled - cv::mean(sampled);
  cv::Mat tmpl;
  patch.convertTo(tmpl, CV_64F);
  const double correlation = centred.dot(tmpl) / (cv::norm(centred) * cv::norm(tmpl) + 1e-12);
  if (!(correlation >= min_correlation)) return std::nullopt;
  return p;
}

// Where `b_from_a` takes each pixel of the anchor's patch (around the
// whole pixel `centre`, radius r, row by row) in view b, from where it
// takes the anchor's feature: the guide's own map, not its tangent. An
// affine map leaves out the warp's curvature, which moves a registered
// patch by about r^2 times it, and the same way all over the image: on the
// near scene it stretched the tracks by 1e-5 at r = 7 and put ku's error
// on seed 1 at +0.014 px, where the whole map gives +0.006.
// Empty when the map is undefined there or folds the patch.
std::vector<Eigen::Vector2d> PatchWarp(const ViewGuide& b_from_a, int a, int b,
                                       const Eigen::Vector2d& anchor, const cv::Point& centre,
                                       int r) {
  const Eigen::Vector2d at = b_from_a(a, b, anchor);
  std::vector<Eigen::Vector2d> warp;
  warp.reserve(static_cast<size_t>((2 * r + 1) * (2 * r + 1)));
  for (int v = -r; v <= r; ++v) {
    for (int u = -r; u <= r; ++u) {
      warp.push_back(b_from_a(a, b, Eigen::Vector2d(centre.x + u, centre.y + v)) - at);
      if (!warp.back().allFinite()) return {};
    }
  }
  // Its tangent at the centre, from the pixels either side.
  const auto pixel = [&](int u, int v) {
    return warp[static_cast<size_t>((v + r) * (2 * r + 1) + u + r)];
  };
  Eigen::Matrix2d A;
  A.col(0) = 0.5 * (pixel(1, 0) - pixel(-1, 0));
  A.col(1) = 0.5 * (pixel(0, 1) - pixel(0, -1));
  if (std::abs(A.determinant()) < 1e-3) return {};
  return warp;
}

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
  if (o.refine_radius_px > 0) out.image = grey.data == image.data ? grey.clone() : grey;
  for (const cv::KeyPoint& k : kept) out.points.emplace_back(k.pt.x - kShiftPx, k.pt.y - kShiftPx);
  return out;
}

void DropImages(std::vector<ViewFeatures>& views) {
  for (ViewFeatures& v : views) v.image.release();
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

std::vector<Track> RefineTracks(const std::vector<ViewFeatures>& views, std::vector<Track> tracks,
                                const ViewGuide& b_from_a, const FeatureOptions& o) {
  if (o.refine_radius_px <= 0) return tracks;
  auto image = [&](int view) -> const cv::Mat& { return views[static_cast<size_t>(view)].image; };
  cv::parallel_for_(cv::Range(0, static_cast<int>(tracks.size())), [&](const cv::Range& range) {
    for (int k = range.start; k < range.end; ++k) {
      Track& track = tracks[static_cast<size_t>(k)];
      const int a = track.seen.front().view;
      const Eigen::Vector2d anchor = track.seen.front().pixel;
      const cv::Mat& image_a = image(a);
      if (image_a.empty()) continue;
      const cv::Point centre(static_cast<int>(std::lround(anchor.x())),
                             static_cast<int>(std::lround(anchor.y())));
      const cv::Mat patch = AnchorPatch(image_a, centre, o.refine_radius_px);
      if (patch.empty()) continue;
      std::vector<Track::Seen> kept = {track.seen.front()};
      for (size_t i = 1; i < track.seen.size(); ++i) {
        const Track::Seen& s = track.seen[i];
        const cv::Mat& image_b = image(s.view);
        if (image_b.empty()) {
          kept.push_back(s);
          continue;
        }
        const std::vector<Eigen::Vector2d> warp =
            PatchWarp(b_from_a, a, s.view, anchor, centre, o.refine_radius_px);
        if (warp.empty()) continue;
        const auto p = Register(image_b, patch, warp, s.pixel, o.refine_min_correlation);
        if (p && (*p - s.pixel).norm() <= o.refine_max_shift_px) kept.push_back({s.view, *p});
      }
      track.seen = std::move(kept);
    }
  });
  tracks.erase(std::remove_if(tracks.begin(), tracks.end(),
                              [](const Track& t) { return t.seen.size() < 2; }),
               tracks.end());
  return tracks;
}

}  // namespace pthead::calib
