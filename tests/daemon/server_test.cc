// The socket server on its own: a Service over the simulated head, the
// server on a socket of the test's, and the harness's clients.
// Lines in and out, a line too long or too slow, and the limits on
// connections, each as server.h promises.
#include "pthead/daemon/server.h"

#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <asio/executor_work_guard.hpp>
#include <asio/post.hpp>
#include <chrono>
#include <cstring>
#include <future>
#include <thread>

#include "pthead/daemon/service.h"
#include "pthead/harness/daemon.h"
#include "test_support.h"

namespace pthead::daemon {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

using Peer = test::RpcClient;

// Whether the server closes `peer` within `limit` (what it sent before is
// read and dropped).
bool ClosedWithin(Peer& peer, std::chrono::milliseconds limit) {
  const auto end = std::chrono::steady_clock::now() + limit;
  while (!peer.closed() && std::chrono::steady_clock::now() < end) {
    (void)peer.ReadLine(std::chrono::duration_cast<std::chrono::milliseconds>(
        end - std::chrono::steady_clock::now()));  // a line or the end: either is read past
  }
  return peer.closed();
}

std::string Request(int id, const std::string& method) {
  return json{{"jsonrpc", "2.0"}, {"id", id}, {"method", method}}.dump() + "\n";
}

class ServerTest : public test::TempDirTest {
 protected:
  void Start(const ServerConfig& server) {
    auto c = LoadConfig(std::string(PTHEAD_SOURCE_DIR) + "/config/sim-head.json");
    ASSERT_TRUE(c.ok()) << c.error().message;
    c->state_dir = (dir_ / "state").string();
    c->server = server;
    auto devices = Devices::Open(*c);
    ASSERT_TRUE(devices.ok()) << devices.error().message;
    auto head = Head::Start(std::move(*devices), *c);
    ASSERT_TRUE(head.ok()) << head.error().message;
    auto store = Store::Open(c->state_dir);
    ASSERT_TRUE(store.ok()) << store.error().message;
    service_.emplace(io_, *c, std::move(*head), std::move(*store));
    auto listening = Server::Listen(io_, *service_, server, socket_.string(), -1);
    ASSERT_TRUE(listening.ok()) << listening.error().message;
    server_ = std::move(*listening);
    io_thread_ = std::thread([this] { io_.run(); });
  }
  void TearDown() override {
    if (io_thread_.joinable()) {
      // Closed and destroyed on the IO thread's side, as ptheadd does.
      std::promise<void> closed;
      asio::post(io_, [&] {
        server_->Close();
        closed.set_value();
      });
      closed.get_future().wait();
      guard_.reset();
      io_.stop();
      io_thread_.join();
    }
    server_.reset();
    service_.reset();
    TempDirTest::TearDown();
  }
  // The number of connections the server holds, read on the IO thread.
  size_t Clients() {
    std::promise<size_t> n;
    asio::post(io_, [&] { n.set_value(server_->Clients()); });
    return n.get_future().get();
  }

  std::filesystem::path socket_ =
      std::filesystem::path("/tmp") / ("pthead-server-" + std::to_string(::getpid()) + ".sock");
  asio::io_context io_;
  asio::executor_work_guard<asio::io_context::executor_type> guard_ = asio::make_work_guard(io_);
  std::optional<Service> service_;
  std::unique_ptr<Server> server_;
  std::thread io_thread_;
};

TEST_F(ServerTest, AnswersEachLineInTurnAndTakesRequestsSplitAcrossWrites) {
  Start(ServerConfig{});
  Peer peer(socket_.string());
  ASSERT_TRUE(peer.connected());
  // Two in one write, then one in three.
  ASSERT_TRUE(peer.SendRaw(Request(1, "status") + Request(2, "version")));
  const std::string third = Request(3, "status");
  ASSERT_TRUE(peer.SendRaw(third.substr(0, 5)));
  std::this_thread::sleep_for(20ms);
  ASSERT_TRUE(peer.SendRaw(third.substr(5, 10)));
  ASSERT_TRUE(peer.SendRaw(third.substr(15)));
  for (int id = 1; id <= 3; ++id) {
    auto line = peer.ReadLine(5s);
    ASSERT_TRUE(line.has_value()) << "no reply to request " << id;
    const json reply = json::parse(*line);
    EXPECT_EQ(reply["id"], id) << *line;
  }
}

TEST_F(ServerTest, ALineTooLongIsAnsweredWithAnErrorAndItsConnectionClosed) {
  Start(ServerConfig{});
  Peer peer(socket_.string());
  ASSERT_TRUE(peer.connected());
  const std::string endless(protocol::kMaxLineBytes + 4096, ' ');
  peer.SendRaw(endless);  // the server may close before it has all of it
  auto line = peer.ReadLine(5s);
  ASSERT_TRUE(line.has_value());
  const json reply = json::parse(*line);
  EXPECT_TRUE(reply.contains("error")) << *line;
  EXPECT_TRUE(ClosedWithin(peer, 5s));
  // The others are served on.
  Peer other(socket_.string());
  ASSERT_TRUE(other.SendRaw(Request(1, "status")));
  EXPECT_TRUE(other.ReadLine(5s).has_value());
}

TEST_F(ServerTest, ALineBegunAndNotFinishedInTimeClosesItsConnection) {
  ServerConfig config;
  config.line_timeout_ms = 200;
  Start(config);
  Peer idle(socket_.string());  // connected, sends nothing: kept
  Peer slow(socket_.string());
  ASSERT_TRUE(slow.SendRaw("{\"jsonrpc\":"));
  EXPECT_TRUE(ClosedWithin(slow, 5s));
  EXPECT_FALSE(ClosedWithin(idle, 300ms));
  ASSERT_TRUE(idle.SendRaw(Request(1, "status")));
  EXPECT_TRUE(idle.ReadLine(5s).has_value());
}

TEST_F(ServerTest, OverTheLimitAStopIsServedAndAnythingElseRefused) {
  ServerConfig config;
  config.max_clients = 1;
  config.reserved_clients = 0;
  Start(config);
  Peer first(socket_.string());
  ASSERT_TRUE(first.SendRaw(Request(1, "status")));
  ASSERT_TRUE(first.ReadLine(5s).has_value());
  ASSERT_EQ(Clients(), 1u);

  Peer over(socket_.string());
  ASSERT_TRUE(over.SendRaw(Request(2, "status")));
  auto refused = over.ReadLine(5s);
  ASSERT_TRUE(refused.has_value());
  const json r = json::parse(*refused);
  ASSERT_TRUE(r.contains("error")) << *refused;
  EXPECT_NE(r["error"]["message"].get<std::string>().find("too many clients (1)"),
            std::string::npos)
      << *refused;
  EXPECT_TRUE(ClosedWithin(over, 5s));

  Peer stopper(socket_.string());
  ASSERT_TRUE(stopper.SendRaw(Request(3, "stop")));
  auto stopped = stopper.ReadLine(5s);
  ASSERT_TRUE(stopped.has_value());
  EXPECT_TRUE(json::parse(*stopped).contains("result")) << *stopped;
  EXPECT_EQ(Clients(), 1u);  // the one within the limit, still served
}

TEST_F(ServerTest, ALiveSocketIsNotTakenOverAndAStaleOneIsReplaced) {
  // A stale socket file, as a crash leaves it: nobody listens behind it.
  {
    const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
    sockaddr_un addr{};
    addr.sun_family = AF_UNIX;
    std::strncpy(addr.sun_path, socket_.c_str(), sizeof addr.sun_path - 1);
    ::unlink(socket_.c_str());
    ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
    ::close(fd);
  }
  Start(ServerConfig{});
  Peer peer(socket_.string());
  ASSERT_TRUE(peer.connected());

  std::promise<Status> second;
  asio::post(io_, [&] {
    auto s = Server::Listen(io_, *service_, ServerConfig{}, socket_.string(), -1);
    second.set_value(s.ok() ? Status() : Status(s.error()));
  });
  const Status refused = second.get_future().get();
  ASSERT_FALSE(refused);
  EXPECT_EQ(refused.error().code, ErrorCode::kBusy);
  EXPECT_NE(refused.error().message.find("another ptheadd is serving"), std::string::npos);
  ASSERT_TRUE(peer.SendRaw(Request(1, "status")));
  EXPECT_TRUE(peer.ReadLine(5s).has_value());
}

}  // namespace
}  // namespace pthead::daemon
