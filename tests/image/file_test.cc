// Image files: their size read from the header alone, and refused before
// decoding when it is more than the caller allows.
#include "pthead/image/file.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <vector>

#include "pthead/image/header.h"
#include "test_support.h"

namespace pthead::image {
namespace {

namespace fs = std::filesystem;

class ImageFile : public pthead::test::TempDirTest {
 protected:
  void Write(const std::string& name, const std::string& text) {
    std::ofstream(dir_ / name) << text;
  }
};

// A 1 KB PNG whose header claims 40000x40000 pixels: refused before decoding.
std::string PngClaiming(std::uint32_t width, std::uint32_t height) {
  std::vector<uchar> png;
  cv::imencode(".png", cv::Mat(4, 4, CV_8U, cv::Scalar(7)), png);
  for (int i = 0; i < 4; ++i) {
    png[static_cast<size_t>(16 + i)] = static_cast<uchar>(width >> (24 - 8 * i));
    png[static_cast<size_t>(20 + i)] = static_cast<uchar>(height >> (24 - 8 * i));
  }
  return {png.begin(), png.end()};
}

TEST_F(ImageFile, ImageHeadersGiveTheSizeWithoutDecoding) {
  const cv::Mat image(30, 40, CV_8U, cv::Scalar(100));
  for (const char* ext : {".png", ".jpg", ".pgm", ".bmp"}) {
    std::vector<uchar> bytes;
    ASSERT_TRUE(cv::imencode(ext, image, bytes)) << ext;
    auto size = ImageSizeFromHeader(std::string(bytes.begin(), bytes.end()));
    ASSERT_TRUE(size.ok()) << ext << ": " << size.error().message;
    EXPECT_EQ(*size, (PixelSize{40, 30})) << ext;
  }
  EXPECT_EQ(*ImageSizeFromHeader("P5\n# a comment\n 640 480\n255\n"), (PixelSize{640, 480}));
  EXPECT_EQ(ImageSizeFromHeader("GIF89a...").error().message, "not a PNG, JPEG, PNM or BMP image");
  EXPECT_EQ(ImageSizeFromHeader("\x89PNG\r\n\x1a\n").error().message, "a damaged PNG header");
  EXPECT_EQ(ImageSizeFromHeader("\xff\xd8\xff\xe0\x00").error().message, "a damaged JPEG header");
}

TEST_F(ImageFile, AnImageClaimingTooManyPixelsIsRefusedBeforeDecoding) {
  Write("bomb.png", PngClaiming(40000, 40000));
  EXPECT_LT(fs::file_size(dir_ / "bomb.png"), 1200u);
  auto r = ReadImage(dir_ / "bomb.png", 40'000'000);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message, (dir_ / "bomb.png").string() +
                                   ": 40000x40000 pixels, more than the 40000000 allowed (a "
                                   "damaged or hostile file, or raise the limit)");
  // Within the bound, a header that lies about the data fails as a value.
  Write("liar.png", PngClaiming(2000, 2000));
  r = ReadImage(dir_ / "liar.png", 40'000'000);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kParse);
  // A lower bound of one's own.
  cv::imwrite((dir_ / "ok.png").string(), cv::Mat(30, 40, CV_8U, cv::Scalar(1)));
  EXPECT_TRUE(ReadImage(dir_ / "ok.png", 40'000'000).ok());
  EXPECT_FALSE(ReadImage(dir_ / "ok.png", 1000).ok());
}

}  // namespace
}  // namespace pthead::image
