// libFuzzer: the image decoders (PNG, JPEG, PNM), bounded to 1 Mpx as a
// caller's header check would bound them.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "pthead/image/codec.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  auto image = pthead::image::Decode(bytes, 1 << 20);
  if (image) (void)pthead::image::EncodePng(*image);
  (void)pthead::image::DecodeJpegGrey(bytes, 1 << 20);
  return 0;
}
