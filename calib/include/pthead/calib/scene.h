// Calibration without a chart, from images to a calibration (issue 38):
// each view's features (features.h), matched between every two views that
// overlap, guided by the head's rotation through the start; joined into
// tracks; solved (scene_solver.h). Refuses, naming the fix, a scene with too
// few features or too little spread, one whose matches do not hold
// together (a repetitive texture), and one where too many matches moved
// between views.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "pthead/calib/features.h"
#include "pthead/calib/files.h"
#include "pthead/calib/scene_result.h"
#include "pthead/calib/scene_solver.h"
#include "pthead/calib/solver.h"

namespace pthead::calib {

struct SceneOptions {
  FeatureOptions features;
  SceneSolveOptions solve;  // its start guides the matching too
  // Each view needs at least this many features, in at least
  // min_cells_share of a 4 x 3 grid of cells over the image.
  int min_features = 100;
  double min_cells_share = 0.75;
  // Points seen in two views or more (the tracks) needed to solve, and
  // the share of matches that must pass the ratio test without the guide
  // (unlike any other feature of their view: not a repetitive texture).
  int min_tracks = 200;
  double min_distinct_share = 0.5;
  // Refused when more than this share of the observations is left outside
  // 3 huber_px of where the solution puts them.
  double max_outlier_share = 0.3;
};

// kDegenerate, naming view `view` and the fix, when its features are too
// few or too little spread over an image of `size`.
Status CheckSceneFeatures(const ViewFeatures& features, int view, ImageSize size,
                          const SceneOptions& options);

// The features of every image (a view's frames may be averaged before),
// each checked.
Result<std::vector<ViewFeatures>> SceneFeatures(const std::vector<cv::Mat>& images,
                                                const SceneOptions& options, ImageSize size);

// The tracks of views' features, seen from `angles` (each view's, as its
// steps say): every two views whose centres the start's rotation puts
// inside the other's image are matched. distinct_share: of a sample of the
// matches, the share that passes the ratio test without the guide.
struct MatchedScene {
  SceneProblem problem;
  double distinct_share = 0;
};
MatchedScene SceneTracks(const std::vector<ViewFeatures>& views, const std::vector<PanTilt>& angles,
                         ImageSize size, const SceneOptions& options);

// Features, tracks and the solve. kDegenerate with a sentence naming the
// fix for too few features, tracks or inliers; kNoConvergence when the
// solve fails.
Result<SceneCalibration> CalibrateScene(const std::vector<cv::Mat>& images,
                                        const std::vector<PanTilt>& angles,
                                        const SceneOptions& options);
// The same from each view's checked features, on images of `size`.
Result<SceneCalibration> CalibrateScene(const std::vector<ViewFeatures>& features,
                                        const std::vector<PanTilt>& angles, ImageSize size,
                                        const SceneOptions& options);

// The share of the features of `before` found again within 1 px of where
// they were in `after`, an image from the same pose (less the matches'
// median shift: a backlash). A static scene's are
// found as often as the images' noise lets them (two frames in a row say
// how often); where something moved between the two, they are not.
double StillShare(const ViewFeatures& before, const ViewFeatures& after,
                  const FeatureOptions& options);

// A scene session's (files.h: target scene) calibration: each view's
// image read from `folder` (at most max_image_pixels; colour turned grey),
// solved from the session's scene.start as the daemon did.
// kInvalidArgument for a chart's session or one without its start.
Result<SceneCalibration> CalibrateSceneSession(const Session& session,
                                               const std::filesystem::path& folder,
                                               std::int64_t max_image_pixels);

}  // namespace pthead::calib
