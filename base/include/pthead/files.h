// Files as every module writes and reads them: whole or not at all, and only
// regular files. A path that names a FIFO, a device, a socket, a directory or
// a symlink is refused, never replaced or opened to block on.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "pthead/result.h"

namespace pthead {

// Now as ISO 8601 UTC with milliseconds: 2026-12-13T03:04:05.123Z.
std::string NowIso8601();

// Ok when `file` is a new name or a regular file, which WriteFileAtomically
// may replace; else an error naming what it is ("is a FIFO").
Status CheckReplaceable(const std::filesystem::path& file);

// Writes `contents` to `file` atomically: a temporary file in the same
// folder, fsync, rename over the target, fsync of the folder. Refuses a
// target that is not a regular file (CheckReplaceable).
Status WriteFileAtomically(const std::filesystem::path& file, const std::string& contents);

// The whole of a regular file of at most `max_bytes`. Opened without
// blocking, so a FIFO named like an image is refused, not waited on.
Result<std::string> ReadRegularFile(const std::filesystem::path& file, std::uint64_t max_bytes);

}  // namespace pthead
