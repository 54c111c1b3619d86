#include "pthead/image/codec.h"

#include <png.h>
// jpeglib.h needs size_t and FILE declared first.
#include <jpeglib.h>
#include <cstddef>
#include <cstdio>

#include <csetjmp>
#include <cstring>
#include <vector>

namespace pthead::image {

namespace {

Error Bad(const std::string& what) { return MakeError(ErrorCode::kParse, what); }

// kInvalidArgument for more than `max` pixels.
Status Bounded(std::int64_t width, std::int64_t height, std::int64_t max) {
  if (width * height <= max) return {};
  return MakeError(ErrorCode::kInvalidArgument,
                   std::to_string(width) + "x" + std::to_string(height) +
                       " pixels, more than the " + std::to_string(max) + " allowed");
}

// ---- PNG (libpng). Errors longjmp back to the setjmp of the function that
// started the read or write; those functions hold nothing with a destructor
// between their setjmp and the end of libpng's work: their callers do.

struct PngIo {
  std::string_view in;
  std::size_t at = 0;
  std::string* out = nullptr;
  std::string error;
};

void PngError(png_structp png, png_const_charp message) {
  static_cast<PngIo*>(png_get_error_ptr(png))->error = message;
  png_longjmp(png, 1);
}
void PngWarning(png_structp, png_const_charp) {}

void PngRead(png_structp png, png_bytep out, png_size_t n) {
  auto* io = static_cast<PngIo*>(png_get_io_ptr(png));
  if (io->in.size() - io->at < n) png_error(png, "the file ends early");
  std::memcpy(out, io->in.data() + io->at, n);
  io->at += n;
}

void PngWrite(png_structp png, png_bytep data, png_size_t n) {
  static_cast<PngIo*>(png_get_io_ptr(png))->out->append(reinterpret_cast<const char*>(data), n);
}
void PngFlush(png_structp) {}

// Reads the header and sets the transformations; *type is the cv::Mat type
// the rows come out as. False on a libpng error (io->error says it).
bool PngStart(png_structp png, png_infop info, int* type, png_uint_32* width, png_uint_32* height) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_info(png, info);
  int depth = 0, color = 0;
  png_get_IHDR(png, info, width, height, &depth, &color, nullptr, nullptr, nullptr);
  png_set_expand(png);  // palettes to RGB, low-bit grey to 8 bits, tRNS to alpha
  png_set_strip_alpha(png);
  if (depth == 16) png_set_swap(png);  // PNG is big-endian
  png_set_bgr(png);
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  const int channels = png_get_channels(png, info);
  const int cv_depth = png_get_bit_depth(png, info) == 16 ? CV_16U : CV_8U;
  *type = CV_MAKETYPE(cv_depth, channels);
  return channels == 1 || channels == 3;
}

bool PngRows(png_structp png, png_infop info, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_read_image(png, rows);
  png_read_end(png, info);
  return true;
}

Result<cv::Mat> DecodePng(std::string_view data, std::int64_t max_pixels) {
  PngIo io;
  io.in = data;
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &io, PngError, PngWarning);
  if (png == nullptr) return Bad("cannot start the PNG decoder");
  png_infop info = png_create_info_struct(png);
  png_set_read_fn(png, &io, PngRead);
  int type = 0;
  png_uint_32 width = 0, height = 0;
  cv::Mat image;
  std::vector<png_bytep> rows;
  bool ok = info != nullptr && PngStart(png, info, &type, &width, &height);
  Status bounded = ok ? Bounded(width, height, max_pixels) : Status{};
  ok = ok && bounded.ok();
  if (ok) {
    image.create(static_cast<int>(height), static_cast<int>(width), type);
    for (int r = 0; r < image.rows; ++r) rows.push_back(image.ptr<png_byte>(r));
    ok = PngRows(png, info, rows.data());
  }
  png_destroy_read_struct(&png, info != nullptr ? &info : nullptr, nullptr);
  if (!bounded) return bounded.error();
  if (!ok) {
    return Bad("a damaged PNG (" +
               (io.error.empty() ? std::string("unsupported format") : io.error) + ")");
  }
  return image;
}

bool PngEncode(png_structp png, png_infop info, const cv::Mat& image, int level, png_bytepp rows) {
  if (setjmp(png_jmpbuf(png))) return false;
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.cols),
               static_cast<png_uint_32>(image.rows), image.depth() == CV_16U ? 16 : 8,
               image.channels() == 1 ? PNG_COLOR_TYPE_GRAY : PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, level);
  png_write_info(png, info);
  if (image.depth() == CV_16U) png_set_swap(png);
  if (image.channels() == 3) png_set_bgr(png);
  png_write_image(png, rows);
  png_write_end(png, info);
  return true;
}

// ---- JPEG (libjpeg-turbo): the same shape, its error manager longjmps.

struct JpegError {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
  char warning[JMSG_LENGTH_MAX];  // the first of mgr.num_warnings
};

void JpegExit(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<JpegError*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}
// Level -1 is a warning about the data: libjpeg decodes on, and fills
// what a truncated frame lacks with grey ("Premature end of JPEG file").
// It is kept, so that such an image is refused; the trace levels are not.
void JpegWarning(j_common_ptr cinfo, int level) {
  if (level >= 0) return;
  auto* e = reinterpret_cast<JpegError*>(cinfo->err);
  if (cinfo->err->num_warnings++ == 0) (*cinfo->err->format_message)(cinfo, e->warning);
}

bool JpegStart(jpeg_decompress_struct* cinfo, JpegError* err, std::string_view data, bool grey,
               int* type) {
  if (setjmp(err->jump)) return false;
  jpeg_create_decompress(cinfo);
  jpeg_mem_src(cinfo, reinterpret_cast<const unsigned char*>(data.data()),
               static_cast<unsigned long>(data.size()));
  jpeg_read_header(cinfo, TRUE);
  const bool one = grey || cinfo->num_components == 1;
  cinfo->out_color_space = one ? JCS_GRAYSCALE : JCS_EXT_BGR;
  jpeg_start_decompress(cinfo);
  *type = one ? CV_8UC1 : CV_8UC3;
  return true;
}

bool JpegRows(jpeg_decompress_struct* cinfo, JpegError* err, unsigned char** rows) {
  if (setjmp(err->jump)) return false;
  while (cinfo->output_scanline < cinfo->output_height) {
    jpeg_read_scanlines(cinfo, rows + cinfo->output_scanline,
                        cinfo->output_height - cinfo->output_scanline);
  }
  jpeg_finish_decompress(cinfo);
  return true;
}

Result<cv::Mat> DecodeJpeg(std::string_view data, bool grey, std::int64_t max_pixels) {
  jpeg_decompress_struct cinfo{};
  JpegError err{};
  cinfo.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = JpegExit;
  err.mgr.emit_message = JpegWarning;
  int type = 0;
  cv::Mat image;
  std::vector<unsigned char*> rows;
  bool ok = JpegStart(&cinfo, &err, data, grey, &type);
  Status bounded = ok ? Bounded(cinfo.output_width, cinfo.output_height, max_pixels) : Status{};
  ok = ok && bounded.ok();
  if (ok) {
    image.create(static_cast<int>(cinfo.output_height), static_cast<int>(cinfo.output_width), type);
    for (int r = 0; r < image.rows; ++r) rows.push_back(image.ptr<unsigned char>(r));
    ok = JpegRows(&cinfo, &err, rows.data());
  }
  jpeg_destroy_decompress(&cinfo);
  if (!bounded) return bounded.error();
  if (!ok) return Bad(std::string("a damaged JPEG (") + err.message + ")");
  if (err.mgr.num_warnings > 0) {
    return Bad(std::string("a truncated or damaged JPEG (") + err.warning +
               "): its missing part would decode as grey");
  }
  return image;
}

// ---- PNM: P5 (grey) and P6 (RGB), binary, maxval up to 65535.

Result<cv::Mat> DecodePnm(std::string_view data, std::int64_t max_pixels) {
  std::size_t at = 2;
  auto number = [&](long* out) {
    for (;;) {  // whitespace and comments
      while (at < data.size() && std::strchr(" \t\r\n", data[at]) != nullptr) ++at;
      if (at < data.size() && data[at] == '#') {
        while (at < data.size() && data[at] != '\n') ++at;
        continue;
      }
      break;
    }
    long v = 0;
    const std::size_t start = at;
    while (at < data.size() && data[at] >= '0' && data[at] <= '9' && at - start < 9) {
      v = v * 10 + (data[at++] - '0');
    }
    *out = v;
    return at > start;
  };
  long width = 0, height = 0, maxval = 0;
  if (!number(&width) || !number(&height) || !number(&maxval) || at >= data.size() || width <= 0 ||
      height <= 0 || maxval <= 0 || maxval > 65535) {
    return Bad("a damaged PNM header");
  }
  if (Status s = Bounded(width, height, max_pixels); !s) return s.error();
  ++at;  // the one whitespace before the data
  const int channels = data[1] == '5' ? 1 : 3;
  const int bytes = maxval > 255 ? 2 : 1;
  const auto need = static_cast<std::size_t>(width) * static_cast<std::size_t>(height) *
                    static_cast<std::size_t>(channels * bytes);
  if (data.size() - at < need) return Bad("a damaged PNM (the file ends early)");
  cv::Mat image(static_cast<int>(height), static_cast<int>(width),
                CV_MAKETYPE(bytes == 2 ? CV_16U : CV_8U, channels));
  const auto* p = reinterpret_cast<const unsigned char*>(data.data() + at);
  for (int r = 0; r < image.rows; ++r) {
    const auto row = static_cast<std::size_t>(image.cols * channels);
    for (std::size_t i = 0; i < row; ++i) {
      // RGB in the file, BGR in the image.
      const std::size_t j = channels == 3 ? i - i % 3 + (2 - i % 3) : i;
      if (bytes == 2) {
        image.ptr<std::uint16_t>(r)[j] = static_cast<std::uint16_t>(p[2 * i] << 8 | p[2 * i + 1]);
      } else {
        image.ptr<std::uint8_t>(r)[j] = p[i];
      }
    }
    p += row * static_cast<std::size_t>(bytes);
  }
  return image;
}

}  // namespace

Result<cv::Mat> Decode(std::string_view data, std::int64_t max_pixels) {
  if (data.size() >= 8 && std::memcmp(data.data(), "\x89PNG\r\n\x1a\n", 8) == 0) {
    return DecodePng(data, max_pixels);
  }
  if (data.size() >= 3 && std::memcmp(data.data(), "\xff\xd8\xff", 3) == 0) {
    return DecodeJpeg(data, false, max_pixels);
  }
  if (data.size() >= 2 && data[0] == 'P' && (data[1] == '5' || data[1] == '6')) {
    return DecodePnm(data, max_pixels);
  }
  if (data.size() >= 2 && data[0] == 'B' && data[1] == 'M') {
    return Bad("a BMP: pthead reads PNG, JPEG and binary PNM; convert it to PNG");
  }
  return Bad("not a PNG, JPEG or binary PNM image");
}

Result<cv::Mat> DecodeJpegGrey(std::string_view data, std::int64_t max_pixels) {
  return DecodeJpeg(data, true, max_pixels);
}

Result<std::string> EncodePng(const cv::Mat& image, int level) {
  if (image.empty() || (image.depth() != CV_8U && image.depth() != CV_16U) ||
      (image.channels() != 1 && image.channels() != 3)) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "a PNG holds 8 or 16-bit images of 1 or 3 channels");
  }
  const cv::Mat contiguous = image.isContinuous() ? image : image.clone();
  std::string out;
  PngIo io;
  io.out = &out;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &io, PngError, PngWarning);
  if (png == nullptr) return MakeError(ErrorCode::kIo, "cannot start the PNG encoder");
  png_infop info = png_create_info_struct(png);
  png_set_write_fn(png, &io, PngWrite, PngFlush);
  std::vector<png_bytep> rows;
  for (int r = 0; r < contiguous.rows; ++r) {
    rows.push_back(const_cast<png_bytep>(contiguous.ptr<png_byte>(r)));
  }
  const bool ok = info != nullptr && PngEncode(png, info, contiguous, level, rows.data());
  png_destroy_write_struct(&png, info != nullptr ? &info : nullptr);
  if (!ok) return MakeError(ErrorCode::kIo, "cannot encode a PNG: " + io.error);
  return out;
}

}  // namespace pthead::image
