#include "pthead/calib/images.h"

#include <string>

#include "pthead/calib/detect.h"
#include "pthead/image/file.h"

namespace pthead::calib {

Result<std::vector<Eigen::Vector2d>> FindChartInImage(const std::filesystem::path& image,
                                                      const Session& session,
                                                      std::int64_t max_image_pixels) {
  auto read = pthead::image::ReadImage(image, max_image_pixels);
  if (!read) return read.error();
  const cv::Mat& pixels = *read;
  if (pixels.cols != session.image_size.width || pixels.rows != session.image_size.height) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "the image is " + std::to_string(pixels.cols) + "x" +
                         std::to_string(pixels.rows) + " but the session's image_size is " +
                         std::to_string(session.image_size.width) + "x" +
                         std::to_string(session.image_size.height));
  }
  return DetectChessboard(pixels, session.chart.cols, session.chart.rows);
}

Result<Problem> BuildProblem(const Session& session, const std::filesystem::path& folder,
                             std::int64_t max_image_pixels) {
  return BuildProblem(session, folder, ChartFinder(FindChartInImage), max_image_pixels);
}

}  // namespace pthead::calib
