// Features of a static scene seen from several head positions, and tracks
// of them across the views (issue 38: calibration without a chart).
//
// Each view's features are SIFT keypoints (OpenCV's features2d), kept
// spread over the image, at sub-pixel positions (less the quarter pixel
// OpenCV before 4.8 puts them off by). Two views are matched
// guided by where the head's motion predicts a feature goes: the pure
// rotation between them through the nominal intrinsics (the camera is off
// the axes, so the views are not related by a homography; the guide's
// radius allows for the parallax and the intrinsics' error), with Lowe's
// ratio test, then gated by a homography fitted robustly with a tolerance
// for parallax. Tracks join the matches across every pair of views that
// overlap; a track that would see one view twice is dropped. Last, each
// track's positions are refined by registering its first view's patch into
// its other views (RefineTracks).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <opencv2/core.hpp>
#include <vector>

#include "pthead/calib/camera_model.h"
#include "pthead/result.h"

namespace pthead::calib {

struct FeatureOptions {
  int max_features = 1500;  // a view's, the strongest in each cell of a grid
  int grid_cols = 8, grid_rows = 6;
  // Matching.
  double guide_radius_px = 40;  // around the predicted position
  double ratio = 0.8;           // Lowe's ratio test
  double gate_px = 12;          // the homography gate's tolerance (parallax)
  // Refining a track (RefineTracks): the patch's half-width (0: not
  // refined), the least normalised correlation a view's patch must have
  // with the anchor's, and the farthest it may move from SIFT's position.
  int refine_radius_px = 7;
  double refine_min_correlation = 0.8;
  double refine_max_shift_px = 2;
};

struct ViewFeatures {
  std::vector<Eigen::Vector2d> points;  // pixels
  cv::Mat descriptors;                  // a row each, CV_32F
  cv::Mat image;  // the 8-bit grey image they were found in, to refine tracks in
};

// The features of an 8- or 16-bit grey image; the image is kept only when
// the options refine tracks (refine_radius_px > 0). kInvalidArgument for an
// empty image.
Result<ViewFeatures> DetectFeatures(const cv::Mat& image, const FeatureOptions& options);

// Releases each view's image, once its tracks are refined: a 40 MP camera's
// 25 views hold about 1 GB.
void DropImages(std::vector<ViewFeatures>& views);

// A match: feature `a` of the first view and `b` of the second.
struct FeatureMatch {
  int a = 0, b = 0;
};

// Matches of two views' features. `b_from_a` maps a pixel of the first
// view to where the head's motion predicts it in the second (the guide).
std::vector<FeatureMatch> MatchFeatures(
    const ViewFeatures& first, const ViewFeatures& second,
    const std::function<Eigen::Vector2d(const Eigen::Vector2d&)>& b_from_a,
    const FeatureOptions& options);

// The guide for a pure rotation: pixel q of a camera turned by
// second_from_first, through `intrinsics` (distortion included).
Eigen::Vector2d RotatedPixel(const Intrinsics& intrinsics, const Eigen::Matrix3d& second_from_first,
                             const Eigen::Vector2d& q);

struct Track {
  struct Seen {
    int view = 0;
    Eigen::Vector2d pixel;
  };
  std::vector<Seen> seen;  // by view, each view at most once
};

// Tracks from every pair's matches (`pairs[k]` the views of matches[k]).
std::vector<Track> JoinTracks(const std::vector<ViewFeatures>& views,
                              const std::vector<std::pair<int, int>>& pairs,
                              const std::vector<std::vector<FeatureMatch>>& matches);

// Each track's positions made consistent with its first view's (the
// anchor): SIFT places a point where its blob's extremum is, and that moves
// with the view's projective warp (on the far scenes it biased ku and kv by
// about +0.08 px; docs/calibration.md, "Scene features").
// So the patch around the anchor's feature is registered into every other
// view of the track: each of its pixels warped where `b_from_a` (the
// guide, view a's pixel to view b's) takes it, its position in view b
// and a gain and an offset of brightness found by Gauss-Newton on the
// bicubically sampled image. A view whose patch correlates less than
// refine_min_correlation, or lands farther than refine_max_shift_px from
// SIFT's position, leaves the track; a track left with one view is
// dropped. Views without their image are left as SIFT placed them.
using ViewGuide = std::function<Eigen::Vector2d(int a, int b, const Eigen::Vector2d&)>;
std::vector<Track> RefineTracks(const std::vector<ViewFeatures>& views, std::vector<Track> tracks,
                                const ViewGuide& b_from_a, const FeatureOptions& options);

}  // namespace pthead::calib
