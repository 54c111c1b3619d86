// Sessions of images: each view's chessboard found with OpenCV (detect.h)
// in its image file (image_file.h). pthead_calib_images, apart from
// pthead_calib so that what solves measured points loads no OpenCV.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <vector>

#include "pthead/calib/files.h"
#include "pthead/result.h"

namespace pthead::calib {

// A ChartFinder (files.h): reads the image within `max_image_pixels`,
// checks its size against the session's image_size and finds the session's
// chessboard in it (DetectChessboard).
Result<std::vector<Eigen::Vector2d>> FindChartInImage(const std::filesystem::path& image,
                                                      const Session& session,
                                                      std::int64_t max_image_pixels);

// BuildProblem (files.h) with FindChartInImage.
Result<Problem> BuildProblem(const Session& session, const std::filesystem::path& folder,
                             std::int64_t max_image_pixels = kMaxImagePixels);

}  // namespace pthead::calib
