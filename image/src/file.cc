#include "pthead/image/file.h"

#include <string>

#include "pthead/files.h"
#include "pthead/image/codec.h"
#include "pthead/image/header.h"

namespace pthead::image {

Result<cv::Mat> ReadImage(const std::filesystem::path& path, std::int64_t max_pixels) {
  // The whole file: a JPEG's frame header may follow large metadata, and
  // the decoder reads it all anyway. No encoding takes more than a few
  // bytes a pixel (16-bit RGBA PNG: 8).
  auto read = ReadRegularFile(path, static_cast<std::uint64_t>(max_pixels) * 8 + 65536);
  if (!read) return read.error();
  const std::string& data = *read;
  auto size = ImageSizeFromHeader(data);
  if (!size) return size.error().With(path.string());
  const std::int64_t pixels = static_cast<std::int64_t>(size->width) * size->height;
  if (size->width <= 0 || size->height <= 0) {
    return MakeError(ErrorCode::kParse, path.string() + ": its header says it is " +
                                            std::to_string(size->width) + "x" +
                                            std::to_string(size->height) + " pixels");
  }
  if (pixels > max_pixels) {
    return MakeError(ErrorCode::kInvalidArgument,
                     path.string() + ": " + std::to_string(size->width) + "x" +
                         std::to_string(size->height) + " pixels, more than the " +
                         std::to_string(max_pixels) +
                         " allowed (a damaged or hostile file, or raise the limit)");
  }
  auto image = Decode(data, max_pixels);
  if (!image) return MakeError(ErrorCode::kParse, path.string() + ": " + image.error().message);
  if (image->cols != size->width || image->rows != size->height) {
    return MakeError(ErrorCode::kParse,
                     path.string() + ": decoded as " + std::to_string(image->cols) + "x" +
                         std::to_string(image->rows) + ", its header says " +
                         std::to_string(size->width) + "x" + std::to_string(size->height));
  }
  return image;
}

}  // namespace pthead::image
