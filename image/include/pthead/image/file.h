// Image files read with their size checked first (header.h).
#pragma once

#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>

#include "pthead/result.h"

namespace pthead::image {

// Reads and decodes an image (8 or 16 bits, as stored) whose header claims
// at most `max_pixels`; errors name the file, and say the size and the
// bound. Never throws.
// (pthead/calib/files.h has the bound sessions are read with,
// kMaxImagePixels.)
Result<cv::Mat> ReadImage(const std::filesystem::path& path, std::int64_t max_pixels);

}  // namespace pthead::image
