#include "pthead/calib/problem.h"

#include <cmath>

namespace pthead::calib {

std::vector<Eigen::Vector3d> Chart::WorldPoints() const {
  if (type == Type::kPoints) return points;
  std::vector<Eigen::Vector3d> corners;
  corners.reserve(static_cast<size_t>(cols * rows));
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < cols; ++i) {
      corners.emplace_back(i * square_size_m, j * square_size_m, 0.0);
    }
  }
  return corners;
}

std::string Chart::Describe() const {
  if (type == Type::kPoints) return std::to_string(points.size()) + " points";
  return "chessboard " + std::to_string(cols) + "x" + std::to_string(rows) + ", " +
         std::to_string(static_cast<int>(std::lround(square_size_m * 1000))) + " mm squares";
}

}  // namespace pthead::calib
