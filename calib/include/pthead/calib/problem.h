// What a calibration is solved from: the chart, and per view the robot's pose
// and the chart points measured in the image.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "pthead/calib/kinematics.h"
#include "pthead/calib/rigid.h"

namespace pthead::calib {

// A calibration chart: a chessboard or an explicit list of 3D points.
struct Chart {
  enum class Type { kChessboard, kPoints };
  Type type = Type::kChessboard;
  int cols = 0;  // chessboard inner corners along a row (i)
  int rows = 0;  // chessboard inner corners down a column (j)
  double square_size_m = 0;
  std::vector<Eigen::Vector3d> points;  // kPoints: the reference points, world frame

  // The chart's reference points in the world frame. For a chessboard, inner
  // corner (i, j) is at (i*s, j*s, 0), i fastest (conventions.md).
  [[nodiscard]] std::vector<Eigen::Vector3d> WorldPoints() const;
  // "chessboard 9x6, 25 mm squares" or "24 points".
  [[nodiscard]] std::string Describe() const;
};

struct ImageSize {
  int width = 0;
  int height = 0;
};

struct View {
  // The pose by the ideal kinematics (for a pan-tilt unit) or as given (for
  // a general robot).
  Rigid base_from_robot;
  // The angles it came from, for a pan-tilt unit: the `axes` kinematics
  // needs them.
  std::optional<PanTilt> pan_tilt;
  // True when the pose comes from the unit's integer steps, exact to the
  // step; false for a general robot pose, which gets a prior (SolveOptions).
  bool pose_exact = true;
  std::vector<Eigen::Vector3d> world;  // chart points, world frame
  std::vector<Eigen::Vector2d> image;  // where they were measured, pixels
};

struct Problem {
  ImageSize image_size;
  std::vector<View> views;
};

}  // namespace pthead::calib
