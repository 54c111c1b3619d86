#include "pthead/daemon/server.h"

#include <grp.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <spdlog/spdlog.h>
#include <algorithm>
#include <array>
#include <asio/steady_timer.hpp>
#include <asio/write.hpp>
#include <cstring>
#include <deque>
#include <filesystem>

namespace pthead::daemon {

using asio::local::stream_protocol;

namespace {

Result<gid_t> GroupId(const std::string& name, const std::string& key) {
  group g{};
  group* found = nullptr;
  std::vector<char> buffer(16384);
  if (::getgrnam_r(name.c_str(), &g, buffer.data(), buffer.size(), &found) != 0 ||
      found == nullptr) {
    return MakeError(ErrorCode::kNotFound,
                     key + ": there is no group \"" + name + "\" on this system");
  }
  return found->gr_gid;
}

}  // namespace

Status CheckGroups(const ServerConfig& config) {
  for (auto [name, key] : {std::pair{&config.socket_group, "server.socket_group"},
                           std::pair{&config.readonly_group, "server.readonly_group"}}) {
    if (name->empty()) continue;
    if (auto gid = GroupId(*name, key); !gid) return gid.error();
  }
  return {};
}

class Connection : public Client, public std::enable_shared_from_this<Connection> {
 public:
  Connection(Server& server, stream_protocol::socket socket)
      : server_(server), socket_(std::move(socket)), line_timer_(socket_.get_executor()) {
    const int fd = socket_.native_handle();
    ucred cred{};
    socklen_t length = sizeof cred;
    if (::getsockopt(fd, SOL_SOCKET, SO_PEERCRED, &cred, &length) == 0) {
      pid = cred.pid;
      uid = cred.uid;
      gid = cred.gid;
    }
    if (server_.readonly_gid_ && uid != 0 && uid != ::geteuid()) {
      std::vector<gid_t> groups(64);
      socklen_t bytes = static_cast<socklen_t>(groups.size() * sizeof(gid_t));
      if (::getsockopt(fd, SOL_SOCKET, SO_PEERGROUPS, groups.data(), &bytes) == 0) {
        groups.resize(bytes / sizeof(gid_t));
      } else {
        groups.clear();
      }
      groups.push_back(gid);
      read_only = std::find(groups.begin(), groups.end(), *server_.readonly_gid_) != groups.end();
    }
  }

  // Serves the connection's requests.
  void Start() { Read(); }

  // A connection over a limit (`why`): its first line is served if it is a
  // `stop` (the safe state is never locked out) and refused with `why`
  // otherwise, or when none comes within a second; then it is closed.
  void StartRefused(std::string why) {
    refused_ = std::move(why);
    ArmLineTimer();
    Read();
  }

  void Send(std::string line) override {
    if (closing_) return;
    line += '\n';
    const size_t limit = static_cast<size_t>(server_.config_.max_queued_kib) * 1024;
    if (queued_ + line.size() > limit) {
      if (line.size() > limit) {
        spdlog::warn(
            "a reply of {} KiB to client pid {} uid {} is more than server.max_queued_kib "
            "({} KiB): dropping the client",
            line.size() / 1024, pid, uid, limit / 1024);
      } else {
        spdlog::warn("client pid {} uid {} reads too slowly ({} KiB unsent): dropping it", pid, uid,
                     queued_ / 1024);
      }
      Close();
      return;
    }
    queued_ += line.size();
    out_.push_back(std::move(line));
    if (!refused_.empty()) close_after_writes_ = true;  // its one answer
    if (!writing_) Write();
  }

  // After what is queued has been written.
  void CloseAfterWrites() {
    close_after_writes_ = true;
    if (!writing_) Close();
  }

  void Close() {
    if (closing_) return;
    closing_ = true;
    asio::error_code ec;
    line_timer_.cancel();
    socket_.shutdown(stream_protocol::socket::shutdown_both, ec);
    socket_.close(ec);
    server_.Remove(this);
  }

 private:
  void Read() {
    socket_.async_read_some(
        asio::buffer(chunk_),
        [self = shared_from_this()](const asio::error_code& ec, size_t n) { self->OnRead(ec, n); });
  }

  void OnRead(const asio::error_code& ec, size_t n) {
    if (closing_) return;
    if (ec) {  // end of file, or the peer went away
      Close();
      return;
    }
    if (pending_.empty()) line_begun_ = true;
    pending_.append(chunk_.data(), n);
    ServeLines();
  }

  // Serves up to kLinesPerTurn of the whole lines received, then lets the
  // other clients have their turn before the next ones: a client that
  // sends thousands of lines at once (and never reads) must not keep a
  // `stop` from another client waiting. Reads again once every whole line
  // is served.
  void ServeLines() {
    if (closing_) return;
    size_t begin = 0;
    int served = 0;
    for (size_t nl;
         served < kLinesPerTurn && (nl = pending_.find('\n', begin)) != std::string::npos;
         begin = nl + 1, ++served) {
      if (nl - begin > protocol::kMaxLineBytes) return TooLong();
      std::string_view line(pending_.data() + begin, nl - begin);
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      Handle(line);
      if (closing_ || close_after_writes_ || heard_) return;
    }
    pending_.erase(0, begin);
    if (begin > 0) line_begun_ = true;  // what is left began after a served line
    if (pending_.find('\n') != std::string::npos) {
      asio::post(socket_.get_executor(), [self = shared_from_this()] { self->ServeLines(); });
      return;
    }
    if (pending_.size() > protocol::kMaxLineBytes) return TooLong();
    // A line begun must be finished in time: a client sending a byte now
    // and then must not hold its slot for good.
    if (!refused_.empty()) {
      // Its one second runs from the connection.
    } else if (pending_.empty()) {
      ++line_epoch_;
      line_timer_.cancel();
    } else if (line_begun_) {
      ArmLineTimer();
    }
    line_begun_ = false;
    Read();
  }

  void ArmLineTimer() {
    ++line_epoch_;
    line_timer_.expires_after(LineTimeout());
    line_timer_.async_wait([self = shared_from_this(), epoch = line_epoch_](
                               const asio::error_code& e) { self->OnLineTimeout(e, epoch); });
  }

  [[nodiscard]] std::chrono::milliseconds LineTimeout() const {
    return refused_.empty() ? std::chrono::milliseconds(server_.config_.line_timeout_ms)
                            : std::chrono::milliseconds(1000);
  }

  void OnLineTimeout(const asio::error_code& ec, std::uint64_t epoch) {
    if (ec || closing_ || epoch != line_epoch_) return;
    if (!refused_.empty()) return Refuse(nullptr);  // said nothing: refused without a hearing
    if (pending_.empty()) return;
    spdlog::warn("client pid {} uid {} left a line unfinished for {} ms: closing it", pid, uid,
                 LineTimeout().count());
    Send(protocol::ErrorLine(
        nullptr, {protocol::kInvalidRequest,
                  "the request line was not finished within " +
                      std::to_string(LineTimeout().count()) + " ms; the connection is closed",
                  nullptr}));
    CloseAfterWrites();
  }

  void Handle(std::string_view line) {
    if (refused_.empty()) return server_.service_.HandleLine(shared_from_this(), line);
    heard_ = true;  // one line only: nothing more is read
    ++line_epoch_;
    auto parsed = protocol::ParseRequest(line);
    if (const auto* request = std::get_if<protocol::Request>(&parsed);
        request != nullptr && request->method == "stop" && !request->notification) {
      spdlog::info("serving a stop from client pid {} uid {} over the limit ({})", pid, uid,
                   refused_);
      return server_.service_.HandleLine(shared_from_this(), line);
    }
    const protocol::RequestId id = std::holds_alternative<protocol::Request>(parsed)
                                       ? std::get<protocol::Request>(parsed).id
                                       : std::get<protocol::Rejection>(parsed).id;
    Refuse(id);
  }

  void Refuse(const protocol::RequestId& id) {
    Send(protocol::ErrorLine(
        id, {protocol::kBusy, refused_, nlohmann::json{{"error", ToString(ErrorCode::kBusy)}}}));
    CloseAfterWrites();
  }

  void TooLong() {
    spdlog::warn("client pid {} uid {} sent a line over {} bytes: closing it", pid, uid,
                 protocol::kMaxLineBytes);
    Send(protocol::ErrorLine(nullptr,
                             {protocol::kInvalidRequest,
                              "line longer than " + std::to_string(protocol::kMaxLineBytes) +
                                  " bytes; the connection is closed",
                              nullptr}));
    CloseAfterWrites();
  }

  void Write() {
    writing_ = true;
    asio::async_write(socket_, asio::buffer(out_.front()),
                      [self = shared_from_this()](const asio::error_code& ec, size_t n) {
                        self->OnWritten(ec, n);
                      });
  }

  void OnWritten(const asio::error_code& ec, size_t n) {
    writing_ = false;
    if (closing_) return;
    if (ec) {
      Close();
      return;
    }
    queued_ -= n;
    out_.pop_front();
    if (!out_.empty()) {
      Write();
    } else if (close_after_writes_) {
      Close();
    }
  }

  Server& server_;
  stream_protocol::socket socket_;
  std::array<char, 65536> chunk_{};
  static constexpr int kLinesPerTurn = 1;
  std::string pending_;      // received, not yet served
  bool line_begun_ = false;  // a new line began in pending_ since the timer was last armed
  asio::steady_timer line_timer_;
  std::uint64_t line_epoch_ = 0;  // which begun line the timer is for
  std::string refused_;           // why it is over a limit; empty when served
  bool heard_ = false;            // over a limit, and its one line read
  std::deque<std::string> out_;
  size_t queued_ = 0;
  bool writing_ = false;
  bool closing_ = false;
  bool close_after_writes_ = false;
};

Server::Server(asio::io_context& io, Service& service, const ServerConfig& config)
    : io_(io), service_(service), config_(config), acceptor_(io) {}

Server::~Server() { Close(); }

Result<std::unique_ptr<Server>> Server::Listen(asio::io_context& io, Service& service,
                                               const ServerConfig& config, const std::string& path,
                                               int listen_fd) {
  std::unique_ptr<Server> server(new Server(io, service, config));
  if (!config.readonly_group.empty()) {
    auto gid = GroupId(config.readonly_group, "server.readonly_group");
    if (!gid) return gid.error();
    server->readonly_gid_ = *gid;
  }
  asio::error_code ec;
  if (listen_fd >= 0) {
    server->acceptor_.assign(stream_protocol(), listen_fd, ec);
    if (ec)
      return MakeError(ErrorCode::kIo, "cannot use the socket systemd passed: " + ec.message());
  } else {
    namespace fs = std::filesystem;
    std::error_code fec;
    if (fs::is_socket(fs::symlink_status(path, fec))) {
      // A live daemon answers; a stale file from a crash does not.
      stream_protocol::socket probe(io);
      probe.connect(stream_protocol::endpoint(path), ec);
      if (!ec) {
        return MakeError(ErrorCode::kBusy, "another ptheadd is serving " + path +
                                               "; stop it first, or give another --socket");
      }
      fs::remove(path, fec);
    } else if (fs::exists(fs::symlink_status(path, fec))) {
      return MakeError(ErrorCode::kIo, path +
                                           " exists and is not a socket; remove it, or give "
                                           "another --socket");
    }
    fs::create_directories(fs::path(path).parent_path(), fec);
    server->acceptor_.open(stream_protocol(), ec);
    const mode_t old = ::umask(0117);  // the socket file is created 0660
    if (!ec) server->acceptor_.bind(stream_protocol::endpoint(path), ec);
    ::umask(old);
    if (!ec && !config.socket_group.empty()) {
      auto gid = GroupId(config.socket_group, "server.socket_group");
      if (!gid) return gid.error();
      if (::chown(path.c_str(), static_cast<uid_t>(-1), *gid) != 0) {
        return MakeError(ErrorCode::kIo, "cannot give " + path + " to group " +
                                             config.socket_group + ": " + std::strerror(errno));
      }
    }
    if (!ec) server->acceptor_.listen(asio::socket_base::max_listen_connections, ec);
    if (ec) return MakeError(ErrorCode::kIo, "cannot listen on " + path + ": " + ec.message());
    server->path_ = path;
  }
  server->Accept();
  return server;
}

std::string Server::OverLimit(const Connection& c) const {
  const ServerConfig& k = config_;
  const auto mine =
      static_cast<size_t>(std::count_if(connections_.begin(), connections_.end(),
                                        [&](const auto& other) { return other->uid == c.uid; }));
  if (connections_.size() >= static_cast<size_t>(k.max_clients)) {
    return "too many clients (" + std::to_string(k.max_clients) + "); try again later";
  }
  if (c.uid != 0 && mine >= static_cast<size_t>(k.max_clients_per_user)) {
    return "too many clients from uid " + std::to_string(c.uid) + " (" +
           std::to_string(k.max_clients_per_user) +
           ", server.max_clients_per_user); close some of them and try again";
  }
  if (c.read_only &&
      connections_.size() >= static_cast<size_t>(k.max_clients - k.reserved_clients)) {
    return "too many clients (" + std::to_string(connections_.size()) + "; the last " +
           std::to_string(k.reserved_clients) +
           " places are kept for clients that may move the head); try again later";
  }
  return "";
}

void Server::Accept() {
  acceptor_.async_accept([this](const asio::error_code& ec, stream_protocol::socket socket) {
    if (closed_) return;
    if (!ec) {
      auto c = std::make_shared<Connection>(*this, std::move(socket));
      if (std::string why = OverLimit(*c); !why.empty()) {
        spdlog::warn("client pid {} uid {} over a limit: {}", c->pid, c->uid, why);
        refused_.insert(c);
        // A few of these at a time, each for at most a second: beyond
        // that, refused without a hearing.
        if (refused_.size() > kRefusedHeard) {
          c->Send(protocol::ErrorLine(
              nullptr,
              {protocol::kBusy, why, nlohmann::json{{"error", ToString(ErrorCode::kBusy)}}}));
          c->CloseAfterWrites();
        } else {
          c->StartRefused(std::move(why));
        }
      } else {
        spdlog::info("client connected: pid {} uid {} gid {}", c->pid, c->uid, c->gid);
        connections_.insert(c);
        service_.Connected(c);
        c->Start();
      }
    } else if (ec != asio::error::operation_aborted) {
      spdlog::warn("accept failed: {}", ec.message());
    }
    Accept();
  });
}

void Server::Remove(Connection* connection) {
  service_.Disconnected(connection);
  for (auto* set : {&connections_, &refused_}) {
    for (auto it = set->begin(); it != set->end(); ++it) {
      if (it->get() == connection) {
        // Keep it alive until its pending handlers have run.
        asio::post(io_, [keep = *it] {});
        set->erase(it);
        return;
      }
    }
  }
}

void Server::Close() {
  if (closed_) return;
  closed_ = true;
  asio::error_code ec;
  acceptor_.close(ec);
  while (!connections_.empty()) (*connections_.begin())->Close();
  while (!refused_.empty()) (*refused_.begin())->Close();
  if (!path_.empty()) {
    std::error_code fec;
    std::filesystem::remove(path_, fec);
  }
}

}  // namespace pthead::daemon
