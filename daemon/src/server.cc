#include "pthead/daemon/server.h"

#include <grp.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <spdlog/spdlog.h>
#include <algorithm>
#include <asio/read_until.hpp>
#include <asio/streambuf.hpp>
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

class Connection : public Client, public std::enable_shared_from_this<Connection> {
 public:
  Connection(Server& server, stream_protocol::socket socket)
      : server_(server), socket_(std::move(socket)), in_(protocol::kMaxLineBytes + 1) {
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

  void Start() { Read(); }

  void Send(std::string line) override {
    if (closing_) return;
    line += '\n';
    const size_t limit = static_cast<size_t>(server_.config_.max_queued_kib) * 1024;
    if (queued_ + line.size() > limit) {
      spdlog::warn("client pid {} uid {} reads too slowly ({} KiB unsent): dropping it", pid, uid,
                   queued_ / 1024);
      Close();
      return;
    }
    queued_ += line.size();
    out_.push_back(std::move(line));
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
    socket_.shutdown(stream_protocol::socket::shutdown_both, ec);
    socket_.close(ec);
    server_.Remove(this);
  }

 private:
  void Read() {
    asio::async_read_until(
        socket_, in_, '\n',
        [self = shared_from_this()](const asio::error_code& ec, size_t n) { self->OnRead(ec, n); });
  }

  void OnRead(const asio::error_code& ec, size_t n) {
    if (closing_) return;
    if (ec == asio::error::not_found) {  // the buffer filled without a newline
      spdlog::warn("client pid {} uid {} sent a line over {} bytes: closing it", pid, uid,
                   protocol::kMaxLineBytes);
      Send(protocol::ErrorLine(nullptr,
                               {protocol::kInvalidRequest,
                                "line longer than " + std::to_string(protocol::kMaxLineBytes) +
                                    " bytes; the connection is closed",
                                nullptr}));
      CloseAfterWrites();
      return;
    }
    if (ec) {  // end of file, or the peer went away
      Close();
      return;
    }
    std::string line(asio::buffers_begin(in_.data()),
                     asio::buffers_begin(in_.data()) + static_cast<std::ptrdiff_t>(n) - 1);
    in_.consume(n);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    server_.service_.HandleLine(shared_from_this(), line);
    if (!closing_) Read();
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
  asio::streambuf in_;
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

void Server::Accept() {
  acceptor_.async_accept([this](const asio::error_code& ec, stream_protocol::socket socket) {
    if (closed_) return;
    if (!ec) {
      auto c = std::make_shared<Connection>(*this, std::move(socket));
      if (connections_.size() >= static_cast<size_t>(config_.max_clients)) {
        spdlog::warn("refusing client pid {} uid {}: {} clients already", c->pid, c->uid,
                     connections_.size());
        connections_.insert(c);
        c->Send(protocol::ErrorLine(
            nullptr,
            {protocol::kBusy,
             "too many clients (" + std::to_string(config_.max_clients) + "); try again later",
             nlohmann::json{{"error", ToString(ErrorCode::kBusy)}}}));
        c->CloseAfterWrites();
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
  for (auto it = connections_.begin(); it != connections_.end(); ++it) {
    if (it->get() == connection) {
      // Keep it alive until its pending handlers have run.
      asio::post(io_, [keep = *it] {});
      connections_.erase(it);
      break;
    }
  }
}

void Server::Close() {
  if (closed_) return;
  closed_ = true;
  asio::error_code ec;
  acceptor_.close(ec);
  while (!connections_.empty()) (*connections_.begin())->Close();
  if (!path_.empty()) {
    std::error_code fec;
    std::filesystem::remove(path_, fec);
  }
}

}  // namespace pthead::daemon
