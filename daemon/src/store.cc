#include "pthead/daemon/store.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <optional>
#include <string_view>
#include <system_error>

#include "pthead/image/codec.h"
#include "pthead/json_io.h"

namespace pthead::daemon {

namespace fs = std::filesystem;

namespace {

constexpr std::string_view kPartial = ".partial";

Error IoError(const std::string& what, const std::error_code& ec) {
  return MakeError(ErrorCode::kIo, what + " (" + ec.message() + ")");
}

// "2026-12-13T03:04:05.123Z" as a file name: no colons.
std::string TimeName() {
  std::string t = pthead::NowIso8601();
  for (char& c : t) {
    if (c == ':') c = '-';
  }
  return t;
}

// Whether `p` (which exists, or whose parent exists) resolves inside `root`.
bool Inside(const fs::path& root, const fs::path& p) {
  std::error_code ec;
  const fs::path real = fs::weakly_canonical(p, ec);
  if (ec) return false;
  auto r = root.begin();
  auto q = real.begin();
  for (; r != root.end(); ++r, ++q) {
    if (q == real.end() || *r != *q) return false;
  }
  return true;
}

}  // namespace

// The state folder's lock: an flock on STATE_DIR/ptheadd.lock, which holds
// the pid of the daemon that has it. The kernel drops it when the process
// ends, however it ends.
class Store::Lock {
 public:
  static Result<std::shared_ptr<const Lock>> Take(const fs::path& dir) {
    const fs::path file = dir / "ptheadd.lock";
    // Held open read-only: a descriptor open for writing would keep the disk
    // from being remounted read-only, and the daemon starts on such a disk.
    int fd = ::open(file.c_str(), O_RDONLY | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0 && errno == EROFS) fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0 && errno == ENOENT) {
      // A read-only folder that never had a lock: nothing to write, nothing to guard.
      spdlog::warn("cannot create {} on a read-only disk: the state folder is not locked",
                   file.string());
      return std::shared_ptr<const Lock>();
    }
    if (fd < 0) {
      return MakeError(ErrorCode::kIo,
                       "cannot open " + file.string() + " (" + std::strerror(errno) + ")");
    }
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
      const int err = errno;
      char pid[32] = {};
      const ssize_t n = ::pread(fd, pid, sizeof pid - 1, 0);
      ::close(fd);
      if (err != EWOULDBLOCK) {
        return MakeError(ErrorCode::kIo,
                         "cannot lock " + file.string() + " (" + std::strerror(err) + ")");
      }
      std::string holder = n > 0 ? std::string(pid, static_cast<size_t>(n)) : "";
      holder.erase(holder.find_last_not_of(" \n") + 1);
      return MakeError(ErrorCode::kBusy, "the state folder " + dir.string() +
                                             " is in use by another ptheadd" +
                                             (holder.empty() ? "" : " (pid " + holder + ")") +
                                             "; stop it first, or give this one its own state_dir");
    }
    // Our pid, for a second daemon to name; on a read-only disk the lock
    // holds all the same, without it.
    const int out = ::open(file.c_str(), O_WRONLY | O_TRUNC | O_CLOEXEC);
    if (out >= 0) {
      const std::string me = std::to_string(::getpid()) + "\n";
      if (::write(out, me.data(), me.size()) < 0) {
        spdlog::warn("cannot write the pid into {}", file.string());
      }
      ::close(out);
    }
    return std::shared_ptr<const Lock>(new Lock(fd));
  }
  ~Lock() { ::close(fd_); }
  Lock(const Lock&) = delete;
  Lock& operator=(const Lock&) = delete;

 private:
  explicit Lock(int fd) : fd_(fd) {}
  int fd_;
};

namespace {

// What a write that did not finish left in a session of an older daemon,
// which wrote its report after the session: temporaries (.name.XXXXXX), in
// the session and its report, and a report without its index.html (written
// last).
void CleanSession(const fs::path& session) {
  std::error_code ec;
  auto is_temporary = [](const std::string& name) {
    return name.size() > 8 && name[0] == '.' && name[name.size() - 7] == '.';
  };
  for (const fs::path& d : {session, session / "report"}) {
    for (const auto& entry : fs::directory_iterator(d, ec)) {
      if (!is_temporary(entry.path().filename().string())) continue;
      spdlog::info("removing {}, left by a write that did not finish", entry.path().string());
      fs::remove(entry.path(), ec);
    }
  }
  if (fs::is_directory(session / "report", ec) &&
      !fs::exists(session / "report" / "index.html", ec)) {
    spdlog::info("removing {}, a report that was not finished", (session / "report").string());
    fs::remove_all(session / "report", ec);
  }
}

}  // namespace

Result<Store> Store::Open(const fs::path& state_dir) {
  std::error_code ec;
  for (const char* sub : {"sessions", "captures"}) {
    fs::create_directories(state_dir / sub, ec);
    if (ec) return IoError("cannot create the state folder " + (state_dir / sub).string(), ec);
  }
  const fs::path real = fs::canonical(state_dir, ec);
  if (ec) return IoError("cannot resolve the state folder " + state_dir.string(), ec);
  // Before anything is cleaned: what looks unfinished may be another
  // daemon's write in progress.
  auto lock = Lock::Take(real);
  if (!lock) return lock.error();
  // What a crash in the middle of WriteFileAtomically leaves: .name.XXXXXX;
  // in the middle of SaveSession: a .<time>.partial folder, and the empty
  // folder reserving its name.
  for (const fs::path& d : {real, real / "sessions", real / "captures"}) {
    for (const auto& entry : fs::directory_iterator(d, ec)) {
      const std::string name = entry.path().filename().string();
      const bool temporary = name.size() > 8 && name[0] == '.' && name[name.size() - 7] == '.';
      const bool partial =
          d == real / "sessions" && name[0] == '.' && name.size() > kPartial.size() &&
          name.compare(name.size() - kPartial.size(), kPartial.size(), kPartial) == 0;
      const bool reservation =
          d == real / "sessions" && entry.is_directory(ec) && fs::is_empty(entry.path(), ec);
      if (temporary || partial || reservation) {
        spdlog::info("removing {}, left by a write that did not finish", entry.path().string());
        fs::remove_all(entry.path(), ec);
      } else if (d == real / "sessions" && entry.is_directory(ec)) {
        CleanSession(entry.path());
      }
    }
  }
  return Store(real, std::move(*lock));
}

Result<calib::CalibrationFile> Store::Current() const {
  std::error_code ec;
  if (!fs::exists(CalibrationPath(), ec)) {
    return MakeError(ErrorCode::kNotFound,
                     "there is no calibration yet: run one with `ptheadctl calibrate`");
  }
  auto current = calib::ReadCalibration(CalibrationPath());
  if (!current) return current;
  // The daemon writes both, the session as one of its own folders.
  const std::string where = CalibrationPath().string() + ": $.";
  if (current->created.empty() || current->session.empty()) {
    return MakeError(ErrorCode::kParse, where + (current->created.empty() ? "created" : "session") +
                                            ": missing (required)");
  }
  // Its report is served from there: a relative path stays in this folder.
  const fs::path session(current->session);
  if (session.is_relative() && std::find(session.begin(), session.end(), "..") != session.end()) {
    return MakeError(
        ErrorCode::kParse,
        where + "session: \"" + current->session.substr(0, 80) +
            "\" climbs out of the state folder; give a folder under it (sessions/NAME) "
            "or an absolute path");
  }
  return current;
}

namespace {

// The session folders, oldest first (their names are their times), but the
// hidden ones an unfinished write leaves.
std::vector<fs::path> SessionFolders(const fs::path& dir) {
  std::error_code ec;
  std::vector<fs::path> sessions;
  for (const auto& entry : fs::directory_iterator(dir / "sessions", ec)) {
    if (entry.is_directory(ec) && entry.path().filename().string()[0] != '.') {
      sessions.push_back(entry.path());
    }
  }
  std::sort(sessions.begin(), sessions.end());
  return sessions;
}

}  // namespace

std::vector<Store::Kept> Store::KeptCalibrations() const {
  const std::vector<fs::path> sessions = SessionFolders(dir_);
  auto read = [](const fs::path& file) -> std::optional<nlohmann::json> {
    if (!fs::is_regular_file(file)) return std::nullopt;
    auto doc = json_io::ReadFile(file.string());
    if (!doc) {
      spdlog::warn("{} is left out of the kept calibrations: {}", file.string(),
                   doc.error().message);
      return std::nullopt;
    }
    return *doc;
  };
  std::vector<Kept> kept;
  // By the calibration's `created`, oldest first.
  std::map<std::string, std::vector<nlohmann::json>> verifies;
  for (const fs::path& folder : sessions) {
    const std::string name = "sessions/" + folder.filename().string();
    if (auto c = read(folder / "calibration.json"); c && c->is_object()) {
      kept.push_back({name, *c, nullptr, {}});
    }
    if (auto v = read(folder / "verification.json"); v && v->is_object()) {
      (*v)["session"] = name;
      verifies[v->value("calibration", "")].push_back(*v);
    }
  }
  for (Kept& k : kept) {
    const auto found = verifies.find(k.calibration.value("created", ""));
    if (found == verifies.end()) continue;
    k.verifications = found->second;
    k.verification = found->second.back();
  }
  return kept;
}

std::vector<nlohmann::json> Store::VerificationsOf(const std::string& created) const {
  std::vector<nlohmann::json> out;
  std::error_code ec;
  const std::vector<fs::path> sessions = SessionFolders(dir_);
  for (const fs::path& folder : sessions) {
    const fs::path file = folder / "verification.json";
    if (!fs::is_regular_file(file, ec)) continue;
    auto v = json_io::ReadFile(file.string());
    if (!v || !v->is_object() || v->value("calibration", "") != created) continue;
    (*v)["session"] = "sessions/" + folder.filename().string();
    out.push_back(std::move(*v));
  }
  return out;
}

Result<calib::CalibrationFile> Store::KeptCalibration(const std::string& session) const {
  const fs::path relative(session);
  const bool plain = relative.is_relative() &&
                     std::distance(relative.begin(), relative.end()) == 2 &&
                     *relative.begin() == "sessions" && relative.filename() != ".." &&
                     relative.filename() != "." && session.find('\0') == std::string::npos;
  if (!plain) {
    return MakeError(ErrorCode::kInvalidArgument,
                     "session \"" + session.substr(0, 80) +
                         "\" is not one of this daemon's sessions: give it as calibration.list "
                         "names it (sessions/NAME)");
  }
  const fs::path file = dir_ / relative / "calibration.json";
  std::error_code ec;
  if (!fs::exists(file, ec)) {
    return MakeError(ErrorCode::kNotFound, session +
                                               " keeps no calibration (a verify's session, a "
                                               "failed run's, or a name calibration.list does not "
                                               "give)");
  }
  auto kept = calib::ReadCalibration(file);
  if (!kept) return kept;
  if (kept->created.empty()) {
    return MakeError(ErrorCode::kParse, file.string() + ": $.created: missing (required)");
  }
  kept->session = relative.string();
  return kept;
}

int Store::LastJob() const {
  std::ifstream in(dir_ / "last_job");
  long n = 0;
  if (!(in >> n) || n < 0 || n > std::numeric_limits<int>::max() / 2) return 0;
  return static_cast<int>(n);
}

Status Store::SaveLastJob(int job) const {
  return pthead::WriteFileAtomically(dir_ / "last_job", std::to_string(job) + "\n");
}

Result<fs::path> Store::SetAsideCalibration() const {
  const fs::path aside = dir_ / ("calibration.json.corrupt-" + TimeName());
  std::error_code ec;
  fs::rename(CalibrationPath(), aside, ec);
  if (ec) return IoError("cannot move " + CalibrationPath().string() + " aside", ec);
  return aside;
}

Status Store::SaveCalibration(const calib::CalibrationFile& calibration) const {
  return calib::WriteCalibration(calibration, CalibrationPath());
}

Result<fs::path> Store::NewSession() const {
  const std::string base = TimeName();
  for (int k = 0; k < 100; ++k) {
    const fs::path p = dir_ / "sessions" / (k == 0 ? base : base + "-" + std::to_string(k));
    std::error_code ec;
    if (fs::create_directories(p, ec)) return p;
    if (ec) return IoError("cannot create a session folder in " + (dir_ / "sessions").string(), ec);
  }
  return MakeError(ErrorCode::kIo, "cannot find a free session folder name for " + base);
}

Result<fs::path> Store::SaveSession(
    const calib::Session& session, const std::vector<std::string>& pngs,
    const std::vector<std::pair<std::string, std::string>>& files,
    const std::function<void(const fs::path& partial, const fs::path& folder)>& also) const {
  // Reserved under its name, written whole in a hidden folder beside it,
  // then renamed over the empty reservation: a kill in the middle leaves an
  // empty reservation and a .partial folder, both removed at start-up.
  auto folder = NewSession();
  if (!folder) return folder.error();
  const fs::path partial =
      folder->parent_path() / ("." + folder->filename().string() + std::string(kPartial));
  std::error_code ec;
  fs::create_directory(partial, ec);
  Status saved = ec ? Status(IoError("cannot create " + partial.string(), ec)) : Status();
  for (size_t k = 0; k < session.views.size() && saved; ++k) {
    saved = pthead::WriteFileAtomically(partial / session.views[k].image, pngs.at(k));
  }
  if (saved) saved = calib::WriteSession(session, partial / "session.json");
  for (const auto& [name, contents] : files) {
    if (saved) saved = pthead::WriteFileAtomically(partial / name, contents);
  }
  if (saved && also) also(partial, *folder);
  if (saved) {
    fs::rename(partial, *folder, ec);  // over the empty reservation
    if (ec) saved = IoError("cannot rename " + partial.string() + " to " + folder->string(), ec);
  }
  if (!saved) {
    fs::remove_all(partial, ec);
    fs::remove(*folder, ec);
    return saved.error();
  }
  return *folder;
}

Status Store::SaveImage(const fs::path& file, const cv::Mat& image) {
  // Level 1: a third of the time of the default for 10% more bytes.
  auto png = image::EncodePng(image, 1);
  if (!png) return MakeError(ErrorCode::kIo, file.string() + ": " + png.error().message);
  return pthead::WriteFileAtomically(file, *png);
}

Result<fs::path> Store::CapturePath(const std::string& requested) const {
  const fs::path captures = dir_ / "captures";
  auto refuse = [&](const std::string& why) {
    const std::string shown = requested.size() > 80 ? requested.substr(0, 80) + "..." : requested;
    return MakeError(ErrorCode::kInvalidArgument, "capture path \"" + shown + "\" " + why +
                                                      "; give a path under " + captures.string());
  };
  if (requested.find('\0') != std::string::npos) return refuse("holds a NUL character");
  if (requested.size() > 1024) return refuse("is too long (at most 1024 bytes)");
  fs::path p =
      requested.empty() ? captures / ("capture-" + TimeName() + ".png") : fs::path(requested);
  for (const auto& part : p) {
    if (part == "..") return refuse("has a \"..\"");
    if (part.string().size() > 255) return refuse("has a name too long (at most 255 bytes)");
  }
  if (p.is_relative()) p = captures / p;
  p = p.lexically_normal();
  if (p.extension() != ".png") return refuse("must end in .png");
  // Only captures/: a session's images, the calibration and the lock are
  // never a capture's to overwrite.
  if (!Inside(captures, p)) return refuse("is outside the captures folder");
  std::error_code ec;
  fs::create_directories(p.parent_path(), ec);
  if (ec) return IoError("cannot create " + p.parent_path().string(), ec);
  // Now that the folders exist, resolve symlinks along the whole path.
  if (!Inside(captures, p)) return refuse("leads out of the captures folder through a symlink");
  if (fs::is_symlink(fs::symlink_status(p, ec))) return refuse("is a symlink");
  return p;
}

}  // namespace pthead::daemon
