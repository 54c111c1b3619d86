// Image files read with their size checked first (pthead/image_header.h).
#pragma once

#include <cstdint>
#include <filesystem>
#include <opencv2/core.hpp>

#include "pthead/calib/files.h"  // kMaxImagePixels
#include "pthead/result.h"

namespace pthead::calib {

// Reads and decodes an image (8 or 16 bits, as stored) whose header claims
// at most `max_pixels`; errors name the file, and say the size and the
// bound. Never throws.
Result<cv::Mat> ReadImage(const std::filesystem::path& path,
                          std::int64_t max_pixels = kMaxImagePixels);

}  // namespace pthead::calib
