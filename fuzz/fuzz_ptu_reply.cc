// libFuzzer: the serial PTU driver's reply parsing.
#include <cstddef>
#include <cstdint>
#include <string>

#include "pthead/drivers/ptu_reply.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string line(reinterpret_cast<const char*>(data), size);
  auto reply = pthead::drivers::ParsePtuReply("PP", pthead::drivers::TrimPtu(line));
  if (reply) (void)pthead::drivers::ParsePtuNumber("PP", *reply);
  return 0;
}
