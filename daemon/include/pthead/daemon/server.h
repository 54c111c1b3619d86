// The Unix stream socket: one JSON-RPC object per line in each direction.
// Lines are at most protocol::kMaxLineBytes (a longer one closes that
// connection after an error reply) and must be finished within
// `line_timeout_ms` once begun; at most `max_clients` connections,
// `max_clients_per_user` from one user other than root, and the last
// `reserved_clients` for clients that may move the head (root, and those
// outside the read-only group). A connection over a limit is heard once:
// a `stop` is served, anything else refused. Each client's unsent output is
// bounded, and a client that falls that far behind (or never reads) is
// dropped, so that no client holds up the others. IO thread only.
#pragma once

#include <sys/types.h>
#include <asio/io_context.hpp>
#include <asio/local/stream_protocol.hpp>

#include <memory>
#include <optional>
#include <set>
#include <string>

#include "pthead/daemon/config.h"
#include "pthead/daemon/service.h"

namespace pthead::daemon {

class Connection;

// kNotFound naming the key when server.socket_group or server.readonly_group
// names no group on this system (what Listen would refuse).
Status CheckGroups(const ServerConfig& config);

class Server {
 public:
  // Listens at `path` (a stale socket file is replaced; a live one is an
  // error), or on `listen_fd` when systemd passed one (socket activation).
  static Result<std::unique_ptr<Server>> Listen(asio::io_context& io, Service& service,
                                                const ServerConfig& config, const std::string& path,
                                                int listen_fd);
  ~Server();
  // Stops accepting and closes every connection.
  void Close();
  [[nodiscard]] size_t Clients() const { return connections_.size(); }

 private:
  friend class Connection;

  Server(asio::io_context& io, Service& service, const ServerConfig& config);
  void Accept();
  void Remove(Connection* connection);
  // Why a new connection is over a limit; empty when it may be served.
  [[nodiscard]] std::string OverLimit(const Connection& c) const;

  static constexpr size_t kRefusedHeard = 16;  // over-limit connections heard at once

  asio::io_context& io_;
  Service& service_;
  ServerConfig config_;
  asio::local::stream_protocol::acceptor acceptor_;
  std::string path_;  // removed on close when we created it
  std::optional<gid_t> readonly_gid_;
  std::set<std::shared_ptr<Connection>> connections_;
  std::set<std::shared_ptr<Connection>> refused_;  // over a limit, heard once
  bool closed_ = false;
};

}  // namespace pthead::daemon
