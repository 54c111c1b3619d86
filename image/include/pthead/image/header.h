// An image file's width and height from its header alone, without
// decoding: a header may claim any size (a 1 KB PNG can claim 40000x40000
// pixels), and decoding it would take that much memory, or end in the
// decoder's exception. Pure and header-only; for files (file.h) and MJPEG frames (drivers).
#pragma once

#include <cctype>
#include <cstdint>
#include <string>
#include <string_view>

#include "pthead/result.h"

namespace pthead::image {

struct PixelSize {
  int width = 0;
  int height = 0;
  friend bool operator==(const PixelSize&, const PixelSize&) = default;
};

namespace header {

inline std::uint32_t BigEndian(std::string_view b, size_t at, size_t bytes) {
  std::uint32_t v = 0;
  for (size_t i = 0; i < bytes; ++i) v = (v << 8) | static_cast<unsigned char>(b[at + i]);
  return v;
}

inline std::uint32_t LittleEndian(std::string_view b, size_t at, size_t bytes) {
  std::uint32_t v = 0;
  for (size_t i = bytes; i-- > 0;) v = (v << 8) | static_cast<unsigned char>(b[at + i]);
  return v;
}

inline Error Damaged(const char* format) {
  return MakeError(ErrorCode::kParse, std::string("a damaged ") + format + " header");
}

// PNG: the IHDR chunk follows the signature (PNG spec, 5.2 and 11.2.2).
inline Result<PixelSize> Png(std::string_view b) {
  if (b.size() < 24 || b.substr(12, 4) != "IHDR") return Damaged("PNG");
  return PixelSize{static_cast<int>(BigEndian(b, 16, 4) & 0x7fffffff),
                   static_cast<int>(BigEndian(b, 20, 4) & 0x7fffffff)};
}

// JPEG: the first start-of-frame segment (ITU T.81, B.2.2), past the others.
inline Result<PixelSize> Jpeg(std::string_view b) {
  size_t at = 2;
  for (int segment = 0; segment < 1000; ++segment) {
    while (at < b.size() && static_cast<unsigned char>(b[at]) == 0xff) ++at;  // fill bytes
    if (at >= b.size()) break;
    const unsigned marker = static_cast<unsigned char>(b[at++]);
    if (marker == 0xd8 || marker == 0x01 || (marker >= 0xd0 && marker <= 0xd7)) continue;
    if (at + 2 > b.size()) break;
    const std::uint32_t length = BigEndian(b, at, 2);
    const bool frame =
        marker >= 0xc0 && marker <= 0xcf && marker != 0xc4 && marker != 0xc8 && marker != 0xcc;
    if (frame) {
      if (at + 7 > b.size()) break;
      return PixelSize{static_cast<int>(BigEndian(b, at + 5, 2)),
                       static_cast<int>(BigEndian(b, at + 3, 2))};
    }
    if (length < 2) break;
    at += length;
  }
  return Damaged("JPEG");
}

// PNM: "P5", whitespace and comments, width, height (netpbm's pgm(5)).
inline Result<PixelSize> Pnm(std::string_view b) {
  size_t at = 2;
  long values[2] = {0, 0};
  for (long& v : values) {
    for (;;) {
      while (at < b.size() && std::isspace(static_cast<unsigned char>(b[at])) != 0) ++at;
      if (at >= b.size() || b[at] != '#') break;
      while (at < b.size() && b[at] != '\n') ++at;
    }
    const size_t start = at;
    while (at < b.size() && std::isdigit(static_cast<unsigned char>(b[at])) != 0 &&
           at - start < 9) {
      v = v * 10 + (b[at++] - '0');
    }
    if (at == start) return Damaged("PNM");
  }
  return PixelSize{static_cast<int>(values[0]), static_cast<int>(values[1])};
}

// BMP: BITMAPINFOHEADER's width and height (a negative height: top down).
inline Result<PixelSize> Bmp(std::string_view b) {
  if (b.size() < 26) return Damaged("BMP");
  const auto width = static_cast<std::int32_t>(LittleEndian(b, 18, 4));
  const auto height = static_cast<std::int32_t>(LittleEndian(b, 22, 4));
  if (width < 0 || height == INT32_MIN) return Damaged("BMP");
  return PixelSize{width, height < 0 ? -height : height};
}

}  // namespace header

// PNG, JPEG, PNM (PGM, PPM, PBM) and BMP; kParse for another format or a
// damaged header.
inline Result<PixelSize> ImageSizeFromHeader(std::string_view b) {
  if (b.size() >= 8 && b.substr(0, 8) == "\x89PNG\r\n\x1a\n") return header::Png(b);
  if (b.size() >= 3 && b.substr(0, 3) == "\xff\xd8\xff") return header::Jpeg(b);
  if (b.size() >= 2 && b[0] == 'P' && b[1] >= '1' && b[1] <= '6') return header::Pnm(b);
  if (b.size() >= 2 && b.substr(0, 2) == "BM") return header::Bmp(b);
  return MakeError(ErrorCode::kParse, "not a PNG, JPEG, PNM or BMP image");
}

}  // namespace pthead::image
