#include "pthead/files.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>

namespace pthead {
namespace fs = std::filesystem;

namespace {

// What a file that is not a regular one is, in words.
const char* KindOf(mode_t mode) {
  if (S_ISDIR(mode)) return "a directory";
  if (S_ISFIFO(mode)) return "a FIFO";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  if (S_ISLNK(mode)) return "a symlink";
  return "not a regular file";
}

}  // namespace

std::string NowIso8601() {
  const auto now = std::chrono::system_clock::now();
  const auto ms =
      std::chrono::duration_cast<std::chrono::milliseconds>(now.time_since_epoch()).count() % 1000;
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[40];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
  char out[48];
  std::snprintf(out, sizeof out, "%s.%03dZ", buf, static_cast<int>(ms));
  return out;
}

Status CheckReplaceable(const fs::path& file) {
  struct stat st {};
  if (::lstat(file.c_str(), &st) != 0) {
    if (errno == ENOENT) return {};
    return MakeError(ErrorCode::kIo, "cannot write " + file.string() + ": " + std::strerror(errno));
  }
  if (S_ISREG(st.st_mode)) return {};
  return MakeError(ErrorCode::kInvalidArgument,
                   "will not write " + file.string() + ": it is " + KindOf(st.st_mode) +
                       ", not a regular file; give the name of a regular file or a new one");
}

Status WriteFileAtomically(const fs::path& file, const std::string& contents) {
  if (Status st = CheckReplaceable(file); !st) return st;
  auto fail = [&](const std::string& what) {
    return MakeError(ErrorCode::kIo, "cannot write " + file.string() + ": " + what + " (" +
                                         std::strerror(errno) + ")");
  };
  const fs::path dir = file.has_parent_path() ? file.parent_path() : fs::path(".");
  std::string tmpl = (dir / ("." + file.filename().string() + ".XXXXXX")).string();
  const int fd = mkstemp(tmpl.data());
  if (fd < 0) return fail("cannot create a temporary file in " + dir.string());
  auto discard = [&](const std::string& what) {
    Error e = fail(what);
    ::close(fd);
    ::unlink(tmpl.c_str());
    return e;
  };
  size_t done = 0;
  while (done < contents.size()) {
    const ssize_t n = ::write(fd, contents.data() + done, contents.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return discard("write failed");
    done += static_cast<size_t>(n);
  }
  if (::fchmod(fd, 0644) != 0 || ::fsync(fd) != 0) return discard("fsync failed");
  ::close(fd);
  // Checked again just before the rename: the window left is the rename's.
  if (Status st = CheckReplaceable(file); !st) {
    ::unlink(tmpl.c_str());
    return st;
  }
  if (::rename(tmpl.c_str(), file.c_str()) != 0) {
    Error e = fail("rename failed");
    ::unlink(tmpl.c_str());
    return e;
  }
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
  return {};
}

Result<std::string> ReadRegularFile(const fs::path& file, std::uint64_t max_bytes) {
  const int fd = ::open(file.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
  if (fd < 0) {
    const int err = errno;
    if (err == ENOENT) return MakeError(ErrorCode::kNotFound, file.string() + ": no such file");
    return MakeError(ErrorCode::kIo, file.string() + ": cannot open it (" + std::strerror(err) +
                                         (err == EACCES ? "; check its permissions)" : ")"));
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    return MakeError(ErrorCode::kIo, file.string() + ": " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode)) {
    return MakeError(ErrorCode::kInvalidArgument, file.string() + ": it is " + KindOf(st.st_mode) +
                                                      ", not a regular file; nothing was read");
  }
  if (static_cast<std::uint64_t>(st.st_size) > max_bytes) {
    return MakeError(ErrorCode::kInvalidArgument,
                     file.string() + ": " + std::to_string(st.st_size) + " bytes, more than the " +
                         std::to_string(max_bytes) + " allowed");
  }
  // Reads block again for a regular file's data (O_NONBLOCK has no effect
  // there); the cap holds even if the file grows meanwhile.
  std::string data;
  data.resize(static_cast<size_t>(st.st_size));
  size_t done = 0;
  for (;;) {
    if (done == data.size()) {
      if (data.size() >= max_bytes) break;
      data.resize(std::min<std::uint64_t>(max_bytes, data.size() + 65536));
    }
    const ssize_t n = ::read(fd, data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return MakeError(ErrorCode::kIo, file.string() + ": " + std::strerror(errno));
    if (n == 0) break;
    done += static_cast<size_t>(n);
  }
  data.resize(done);
  char extra;
  if (done >= max_bytes && ::read(fd, &extra, 1) == 1) {
    return MakeError(ErrorCode::kInvalidArgument, file.string() + ": more than the " +
                                                      std::to_string(max_bytes) + " bytes allowed");
  }
  return data;
}

}  // namespace pthead
