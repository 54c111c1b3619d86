// pthead's own codecs against OpenCV's imgcodecs (which the tests alone
// still link): the same pixels either way, and damaged files as errors.
#include "pthead/image/codec.h"

#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <random>

namespace pthead::image {
namespace {

cv::Mat Noise(int type, std::uint64_t seed) {
  cv::Mat m(37, 53, type);  // odd sizes: no row is a multiple of anything
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, CV_MAT_DEPTH(type) == CV_16U ? 65536 : 256);
  return m;
}

std::string Encoded(const std::string& ext, const cv::Mat& m) {
  std::vector<uchar> bytes;
  EXPECT_TRUE(cv::imencode(ext, m, bytes)) << ext;
  return {bytes.begin(), bytes.end()};
}

bool Same(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(Codec, PngRoundTripsEveryDepthAndChannelCountBothWays) {
  for (int type : {CV_8UC1, CV_16UC1, CV_8UC3, CV_16UC3}) {
    const cv::Mat m = Noise(type, static_cast<std::uint64_t>(type) + 1);
    // Ours to OpenCV's and back.
    auto png = EncodePng(m, 1);
    ASSERT_TRUE(png.ok()) << png.error().message;
    const std::vector<uchar> bytes(png->begin(), png->end());
    EXPECT_TRUE(Same(cv::imdecode(bytes, cv::IMREAD_UNCHANGED), m)) << type;
    // OpenCV's to ours.
    auto back = Decode(Encoded(".png", m));
    ASSERT_TRUE(back.ok()) << back.error().message;
    EXPECT_TRUE(Same(*back, m)) << type;
  }
  // A PNG with alpha comes out without it.
  const cv::Mat bgra = Noise(CV_8UC4, 9);
  auto no_alpha = Decode(Encoded(".png", bgra));
  ASSERT_TRUE(no_alpha.ok());
  cv::Mat bgr;
  cv::extractChannel(bgra, bgr, 0);
  cv::Mat b0;
  cv::extractChannel(*no_alpha, b0, 0);
  EXPECT_EQ(no_alpha->type(), CV_8UC3);
  EXPECT_TRUE(Same(b0, bgr));
  // Not what a PNG holds.
  EXPECT_FALSE(EncodePng(cv::Mat(4, 4, CV_32F)).ok());
  EXPECT_FALSE(EncodePng(cv::Mat(4, 4, CV_8UC2)).ok());
  EXPECT_FALSE(EncodePng(cv::Mat()).ok());
}

TEST(Codec, JpegAndPnmDecodeAsOpenCvDoes) {
  for (int type : {CV_8UC1, CV_8UC3}) {
    const std::string jpeg = Encoded(".jpg", Noise(type, 3));
    const std::vector<uchar> bytes(jpeg.begin(), jpeg.end());
    auto ours = Decode(jpeg);
    ASSERT_TRUE(ours.ok()) << ours.error().message;
    EXPECT_TRUE(Same(*ours, cv::imdecode(bytes, cv::IMREAD_UNCHANGED))) << type;
    auto grey = DecodeJpegGrey(jpeg);
    ASSERT_TRUE(grey.ok());
    EXPECT_LE(cv::norm(*grey, cv::imdecode(bytes, cv::IMREAD_GRAYSCALE), cv::NORM_INF), 1.0);
  }
  for (int type : {CV_8UC1, CV_16UC1, CV_8UC3, CV_16UC3}) {
    const cv::Mat m = Noise(type, 5);
    auto ours = Decode(Encoded(CV_MAT_CN(type) == 1 ? ".pgm" : ".ppm", m));
    ASSERT_TRUE(ours.ok()) << ours.error().message;
    EXPECT_TRUE(Same(*ours, m)) << type;
  }
  auto commented = Decode(std::string("P5\n# made by hand\n2 1\n255\n") + "\x07\x09");
  ASSERT_TRUE(commented.ok());
  EXPECT_EQ(commented->at<uchar>(0, 1), 9);
}

TEST(Codec, DamagedFilesAreErrorsThatSaySo) {
  const std::string png = Encoded(".png", Noise(CV_8UC1, 7));
  for (size_t cut : {size_t{20}, size_t{60}, png.size() / 2, png.size() - 13}) {
    auto r = Decode(png.substr(0, cut));
    ASSERT_FALSE(r.ok()) << cut;
    EXPECT_EQ(r.error().code, ErrorCode::kParse);
    EXPECT_EQ(r.error().message.rfind("a damaged PNG", 0), 0u) << r.error().message;
  }
  std::string corrupt = png;
  for (size_t i = 40; i < corrupt.size(); i += 7) corrupt[i] = static_cast<char>(corrupt[i] ^ 0x5a);
  EXPECT_FALSE(Decode(corrupt).ok());
  const std::string jpeg = Encoded(".jpg", Noise(CV_8UC1, 7));
  EXPECT_FALSE(Decode(jpeg.substr(0, 30)).ok());
  // Cut after its header: libjpeg decodes on with a grey bottom, and warns.
  for (const auto& cut : {Decode(jpeg.substr(0, jpeg.size() * 2 / 3)),
                          DecodeJpegGrey(jpeg.substr(0, jpeg.size() * 2 / 3))}) {
    ASSERT_FALSE(cut.ok());
    EXPECT_EQ(cut.error().message.rfind("a truncated or damaged JPEG (", 0), 0u)
        << cut.error().message;
  }
  EXPECT_FALSE(Decode("P5\n2 2\n255\n\x01").ok());   // ends early
  EXPECT_FALSE(Decode("P5\n2 2\n70000\n").ok());     // maxval
  EXPECT_FALSE(Decode("P5\n-2 2\n255\n0000").ok());  // width
  EXPECT_EQ(Decode(Encoded(".bmp", Noise(CV_8UC3, 1))).error().message,
            "a BMP: pthead reads PNG, JPEG and binary PNM; convert it to PNG");
  EXPECT_EQ(Decode("GIF89a").error().message, "not a PNG, JPEG or binary PNM image");
  EXPECT_FALSE(Decode("").ok());
  // More pixels than allowed: refused before anything is allocated.
  const cv::Mat big(300, 400, CV_8U, cv::Scalar(3));
  for (const char* ext : {".png", ".jpg", ".pgm"}) {
    auto r = Decode(Encoded(ext, big), 100'000);
    ASSERT_FALSE(r.ok()) << ext;
    EXPECT_EQ(r.error().message, "400x300 pixels, more than the 100000 allowed") << ext;
    EXPECT_TRUE(Decode(Encoded(ext, big), 120'000).ok()) << ext;
  }
  EXPECT_FALSE(DecodeJpegGrey(Encoded(".jpg", big), 100'000).ok());
}

}  // namespace
}  // namespace pthead::image
