// libFuzzer: the session.json reader (FUZZ_SESSION) or the daemon's config
// reader (FUZZ_CONFIG), from a file as they are used.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <fstream>
#include <string>

#ifdef FUZZ_CONFIG
#include "pthead/daemon/config.h"
#else
#include "pthead/calib/files.h"
#endif

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::string path = "/tmp/pthead-fuzz-" + std::to_string(::getpid()) + ".json";
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
#ifdef FUZZ_CONFIG
  (void)pthead::daemon::LoadConfig(path);
#else
  (void)pthead::calib::ReadSession(path);
#endif
  return 0;
}
