// libFuzzer: the protocol's line parser and reply reader.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "pthead/protocol/jsonrpc.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  auto request = pthead::protocol::ParseRequest(line);
  if (auto* rejection = std::get_if<pthead::protocol::Rejection>(&request)) {
    (void)pthead::protocol::ErrorLine(rejection->id, rejection->error);
  } else {
    const auto& r = std::get<pthead::protocol::Request>(request);
    (void)pthead::protocol::ResultLine(r.id, r.params);
  }
  (void)pthead::protocol::ParseResponse(line);
  return 0;
}
