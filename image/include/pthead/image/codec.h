// Image files in memory, to and from cv::Mat, never throwing.
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <string>
#include <string_view>

#include "pthead/result.h"

namespace pthead::image {

// Decodes a PNG (8 or 16 bits; grey, grey and alpha, RGB, RGBA or a
// palette), a JPEG (grey or colour) or a binary PNM (P5 grey, P6 colour,
// maxval up to 65535). Grey comes out CV_8UC1 or CV_16UC1, colour as BGR
// CV_8UC3 or CV_16UC3; alpha is dropped. kParse, saying what is wrong,
// for anything else (BMP included: convert it to PNG), and kInvalidArgument
// for an image of more than `max_pixels`, refused before it is allocated.
Result<cv::Mat> Decode(std::string_view data, std::int64_t max_pixels = 40'000'000);

// A JPEG decoded to 8-bit grey (a camera's MJPEG frame).
Result<cv::Mat> DecodeJpegGrey(std::string_view data, std::int64_t max_pixels = 40'000'000);

// A PNG of an 8 or 16-bit image of 1 (grey) or 3 (BGR) channels, at zlib
// `level` (1: a third of the default's time for 10% more bytes).
Result<std::string> EncodePng(const cv::Mat& image, int level = 1);

}  // namespace pthead::image
