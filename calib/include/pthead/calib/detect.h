// Chessboard detection with the orientation rule of conventions.md.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "pthead/result.h"

namespace pthead::calib {

// Finds the cols x rows inner corners of a chessboard in an 8- or 16-bit
// grey or colour image, to sub-pixel accuracy (OpenCV's
// findChessboardCornersSB with CALIB_CB_ACCURACY). Corners come in the
// chart's order, i fastest: corner (0, 0) has a black square diagonally
// outside it, and the board's x and y axes turn as the image's u and v do;
// where that leaves a half turn open (cols + rows even), corner (0, 0) is
// the candidate nearest the image's top-left corner.
// Fails with kChartNotFound and the reason (not found, too blurred).
Result<std::vector<Eigen::Vector2d>> DetectChessboard(const cv::Mat& image, int cols, int rows);

// The corners found before (DetectChessboard) in a new frame of the same,
// barely moved view, each refined from where it was: a fraction of a
// millisecond where a detection takes tens (the vision settle follows a
// ringing head this way). kChartNotFound where a corner is not within
// 3 px of where it was: detect it anew.
Result<std::vector<Eigen::Vector2d>> TrackChessboard(const cv::Mat& image,
                                                     const std::vector<Eigen::Vector2d>& corners,
                                                     int cols, int rows);

// The corners in a frame of a view seen before: followed from `previous`
// (TrackChessboard) where it is given and they can be, else detected anew
// in the frame as 8-bit grey (DetectChessboard).
Result<std::vector<Eigen::Vector2d>> FollowChessboard(const cv::Mat& image,
                                                      const std::vector<Eigen::Vector2d>* previous,
                                                      int cols, int rows);

// The same in each of several frames of one still view, each corner the
// mean of its positions (the frames' noise averages out; kChartNotFound
// naming the frame where one fails).
Result<std::vector<Eigen::Vector2d>> DetectChessboardAveraged(const std::vector<cv::Mat>& frames,
                                                              int cols, int rows);

// The image noise fresh in every frame (px, one sigma on u and on v), from
// the same corners found in several frames of one still view: their spread
// about their mean over the frames, each frame's corners taken about their
// own mean (what moves all corners alike, a head's residual ring, is not
// noise): sqrt(sum / (2 (frames - 1) (corners - 1))). kInvalidArgument for
// fewer than 2 frames or 2 corners, or for frames of different counts.
Result<double> FreshNoisePx(const std::vector<std::vector<Eigen::Vector2d>>& frames);

// The image as 8-bit grey, whatever its depth and channels.
cv::Mat ToGrey8(const cv::Mat& image);

}  // namespace pthead::calib
