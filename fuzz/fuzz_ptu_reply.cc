// libFuzzer: the serial PTU driver's reply parsing (events, banners, replies).
#include <cstddef>
#include <cstdint>
#include <string>

#include "pthead/drivers/ptu_reply.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  namespace d = pthead::drivers;
  const std::string line(reinterpret_cast<const char*>(data), size);
  // As the driver reads a line: its limit events off, a banner noticed.
  std::string axes;
  const std::string rest = d::TakeLimitEvents(d::TrimPtu(line), &axes);
  if (axes.size() * 2 + rest.size() != d::TrimPtu(line).size()) __builtin_trap();
  (void)d::IsPowerUpBanner(rest);
  auto reply = d::ParsePtuReply("PP", rest);
  if (reply) {
    (void)d::IsVerboseAnswer(*reply);
    (void)d::ParsePtuNumber("PP", *reply);
  }
  return 0;
}
