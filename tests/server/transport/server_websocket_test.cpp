// The transport's WebSocket side over real sockets on 127.0.0.1 (ephemeral ports).
#include "server/transport/server.h"
#include "tests/server/transport/test_clients.h"

#include <gtest/gtest.h>

#include <atomic>
#include <condition_variable>
#include <future>
#include <memory>
#include <mutex>
#include <set>
#include <stdexcept>

namespace flexi::server {
namespace {

using namespace test;

/// Echoes every message. Commands: "throw" throws, "flood:N:S" sends N messages of S bytes,
/// "latest:N:S" one message of S bytes, then N sendLatest groups (binary "frame i", text
/// "summary i") of one slot, then "end"; "latest:N:S:G" the same with frame i of i * G bytes,
/// "close" closes with 4000 "bye", "who" answers with the upgrade target and remote address,
/// "hold" waits until release() (at most 10 s), then answers "held". Counts the handler calls of
/// one connection that overlap (TearDown expects none); HandlersRunOnWorkersAndLeaveTheIoThreadFree
/// holds every worker and shows the I/O thread still serving.
class EchoWs : public WebSocketHandler {
 public:
  UpgradeDecision onUpgrade(const Request& req) override {
    std::string_view target(req.target().data(), req.target().size());
    if (target.substr(0, 3) != "/ws") return UpgradeDecision::reject(http::status::not_found, "no such endpoint");
    return negotiateSubprotocol(req, "flexistickers.v1");
  }
  void onOpen(const std::shared_ptr<Connection>& conn) override {
    Enter e(*this, conn->id());
    ++opens;
  }
  void onMessage(const std::shared_ptr<Connection>& conn, std::string payload, bool binary) override {
    Enter e(*this, conn->id());
    if (payload == "throw") throw std::runtime_error("handler bug");
    if (payload == "close") return conn->close(4000, "bye");
    if (payload == "hold") {
      {
        std::unique_lock l(hold_mutex);
        ++holding;
        hold_cv.notify_all();
        hold_cv.wait_for(l, 10s, [&] { return released; });
        --holding;
      }
      return conn->send("held");
    }
    if (payload == "who") {
      return conn->send(std::string(conn->upgradeRequest().target()) + " " +
                        conn->remoteEndpoint().address().to_string() + " " + conn->subprotocol());
    }
    if (payload.rfind("flood:", 0) == 0) {
      const std::size_t colon = payload.find(':', 6);
      const int n = std::stoi(payload.substr(6, colon - 6));
      const std::string chunk(std::stoul(payload.substr(colon + 1)), 'f');
      for (int i = 0; i < n; ++i) conn->send(chunk, true);
      ++floods_done;
      return;
    }
    if (payload.rfind("latest:", 0) == 0) {
      const std::size_t colon = payload.find(':', 7), colon2 = payload.find(':', colon + 1);
      const int n = std::stoi(payload.substr(7, colon - 7));
      const std::size_t growth = colon2 == std::string::npos ? 0 : std::stoul(payload.substr(colon2 + 1));
      conn->send(std::string(std::stoul(payload.substr(colon + 1, colon2 - colon - 1)), 'b'), true);
      for (int i = 1; i <= n; ++i) {
        std::vector<Connection::Message> group;
        group.emplace_back(growth ? std::string(growth * i, 'x') : "frame " + std::to_string(i), true);
        group.emplace_back("summary " + std::to_string(i), false);
        conn->sendLatest(std::move(group), 1);
      }
      conn->send("end");
      return;
    }
    conn->send(std::move(payload), binary);
  }
  void onRateLimited(const std::shared_ptr<Connection>& conn) override {
    Enter e(*this, conn->id());
    conn->send("rate-limited");
  }
  void onClose(const std::shared_ptr<Connection>& conn, const CloseInfo& info) override {
    Enter e(*this, conn->id());
    std::lock_guard l(mutex);
    closes.push_back(info);
  }

  std::vector<CloseInfo> closeInfos() {
    std::lock_guard l(mutex);
    return closes;
  }

  /// Waits until `n` "hold" calls are inside at once (at most `timeout`).
  bool waitHolding(int n, std::chrono::milliseconds timeout) {
    std::unique_lock l(hold_mutex);
    return hold_cv.wait_for(l, timeout, [&] { return holding >= n; });
  }
  void release() {
    std::lock_guard l(hold_mutex);
    released = true;
    hold_cv.notify_all();
  }

  std::atomic<int> opens{0};
  std::atomic<int> floods_done{0};
  std::atomic<int> overlaps{0};

 private:
  struct Enter {
    Enter(EchoWs& w, std::uint64_t id) : w(w), id(id) {
      std::lock_guard l(w.mutex);
      if (!w.busy.insert(id).second) ++w.overlaps;
    }
    ~Enter() {
      std::lock_guard l(w.mutex);
      w.busy.erase(id);
    }
    EchoWs& w;
    std::uint64_t id;
  };
  std::mutex mutex;
  std::set<std::uint64_t> busy;
  std::vector<CloseInfo> closes;
  std::mutex hold_mutex;
  std::condition_variable hold_cv;
  int holding = 0;
  bool released = false;
};

ServerOptions testOptions() {
  ServerOptions o;
  o.port = 0;
  o.io_threads = 2;
  o.worker_threads = 3;
  o.drain_timeout = 3000ms;
  o.ws_close_timeout = 2000ms;
  return o;
}

class WebSocketServerTest : public ::testing::Test {
 protected:
  void startServer(ServerOptions options) {
    server_ = std::make_unique<Server>(
        std::move(options), [](Request req) -> HttpResponse { return makeTextResponse(req, http::status::ok, "http"); },
        ws_);
    Status st = server_->start();
    ASSERT_TRUE(st.isOk()) << st.toString();
  }
  void TearDown() override {
    if (server_) server_->stop();
    EXPECT_EQ(ws_->overlaps, 0) << "handler calls of one connection overlapped";
  }
  std::uint16_t port() const { return server_->port(); }
  TransportMetricsSnapshot metrics() const { return server_->metrics(); }

  std::shared_ptr<EchoWs> ws_ = std::make_shared<EchoWs>();
  std::unique_ptr<Server> server_;
};

TEST_F(WebSocketServerTest, EchoesTextAndBinaryAndKeepsTheOrderOf1000Messages) {
  startServer(testOptions());
  WsClient c;
  ASSERT_FALSE(c.connect(port())) << "handshake";
  ASSERT_FALSE(c.write("hello"));
  auto m = c.read();
  ASSERT_FALSE(m.ec) << m.ec.message();
  EXPECT_EQ(m.data, "hello");
  EXPECT_FALSE(m.binary);
  const std::string bytes("\x00\x01\xff\x7f", 4);
  ASSERT_FALSE(c.write(bytes, /*binary=*/true));
  m = c.read();
  ASSERT_FALSE(m.ec);
  EXPECT_EQ(m.data, bytes);
  EXPECT_TRUE(m.binary);

  for (int i = 0; i < 1000; ++i) ASSERT_FALSE(c.write(std::to_string(i), i % 2 == 1));
  for (int i = 0; i < 1000; ++i) {
    m = c.read();
    ASSERT_FALSE(m.ec) << "message " << i << ": " << m.ec.message();
    ASSERT_EQ(m.data, std::to_string(i));
    ASSERT_EQ(m.binary, i % 2 == 1);
  }
  EXPECT_EQ(metrics().open_websockets, 1u);
  ASSERT_FALSE(c.close(1000));
  ASSERT_TRUE(waitFor([&] { return ws_->closeInfos().size() == 1; }));
  const CloseInfo info = ws_->closeInfos()[0];
  EXPECT_EQ(info.code, 1000);
  EXPECT_TRUE(info.by_peer);
  EXPECT_TRUE(waitFor([&] { return metrics().open_websockets == 0 && metrics().open_connections == 0; }));
}

TEST_F(WebSocketServerTest, ConnectionExposesUpgradeTargetRemoteAndSubprotocol) {
  startServer(testOptions());
  WsClient c;
  ASSERT_FALSE(c.connect(port(), "/ws?session=abc123"));
  ASSERT_FALSE(c.write("who"));
  auto m = c.read();
  ASSERT_FALSE(m.ec);
  EXPECT_EQ(m.data, "/ws?session=abc123 127.0.0.1 flexistickers.v1");
  // Application-initiated close: what was sent first arrives first, then the close frame.
  ASSERT_FALSE(c.write("ping-before-close"));
  ASSERT_FALSE(c.write("close"));
  m = c.read();
  ASSERT_FALSE(m.ec);
  EXPECT_EQ(m.data, "ping-before-close");
  EXPECT_EQ(c.readUntilClosed(), 4000);
  EXPECT_EQ(std::string(c.ws.reason().reason.c_str()), "bye");
}

TEST_F(WebSocketServerTest, NegotiatesTheSubprotocol) {
  startServer(testOptions());
  {
    WsClient c;
    ASSERT_FALSE(c.connect(port(), "/ws", "flexistickers.v1"));
    EXPECT_EQ(c.handshake_response[http::field::sec_websocket_protocol], "flexistickers.v1");
  }
  {
    WsClient c;
    ASSERT_FALSE(c.connect(port(), "/ws", "other.v2, flexistickers.v1"));
    EXPECT_EQ(c.handshake_response[http::field::sec_websocket_protocol], "flexistickers.v1");
  }
  {
    WsClient c;  // offers none: accepted without a subprotocol
    ASSERT_FALSE(c.connect(port(), "/ws", ""));
    EXPECT_EQ(c.handshake_response.count(http::field::sec_websocket_protocol), 0u);
  }
  {
    WsClient c;  // offers only others: refused before the upgrade
    EXPECT_EQ(c.connect(port(), "/ws", "other.v2"), websocket::error::upgrade_declined);
    EXPECT_EQ(c.handshake_response.result(), http::status::bad_request);
  }
  {
    WsClient c;  // the application's upgrade hook refuses the path
    EXPECT_EQ(c.connect(port(), "/elsewhere"), websocket::error::upgrade_declined);
    EXPECT_EQ(c.handshake_response.result(), http::status::not_found);
  }
  EXPECT_TRUE(waitFor([&] { return ws_->opens == 3; }));  // onOpen runs on a worker, after the handshake
}

TEST_F(WebSocketServerTest, OriginNotOnTheAllowListGets403) {
  ServerOptions o = testOptions();
  o.allowed_origins = {"http://good.example:8080"};
  startServer(o);
  {
    WsClient c;
    EXPECT_EQ(c.connect(port(), "/ws", "flexistickers.v1", "http://evil.example"), websocket::error::upgrade_declined);
    EXPECT_EQ(c.handshake_response.result(), http::status::forbidden);
  }
  {
    WsClient c;
    EXPECT_FALSE(c.connect(port(), "/ws", "flexistickers.v1", "HTTP://GOOD.example:8080"));
  }
  {
    WsClient c;  // no Origin (not a browser): allowed
    EXPECT_FALSE(c.connect(port(), "/ws", "flexistickers.v1", ""));
  }
  EXPECT_EQ(metrics().rejected_403, 1u);
  EXPECT_TRUE(waitFor([&] { return ws_->opens == 2; }));  // onOpen runs on a worker, after the handshake
}

TEST_F(WebSocketServerTest, MessageOverTheLimitClosesWith1009) {
  ServerOptions o = testOptions();
  o.max_ws_message_bytes = 1024;
  startServer(o);
  WsClient c;
  ASSERT_FALSE(c.connect(port()));
  ASSERT_FALSE(c.write(std::string(1024, 'x')));  // at the limit: fine
  auto m = c.read();
  ASSERT_FALSE(m.ec);
  EXPECT_EQ(m.data.size(), 1024u);
  ASSERT_FALSE(c.write(std::string(2000, 'x')));
  EXPECT_EQ(c.readUntilClosed(), 1009) << c.last_error.message();
  ASSERT_TRUE(waitFor([&] { return ws_->closeInfos().size() == 1; }));
  EXPECT_EQ(ws_->closeInfos()[0].code, 1009);
  EXPECT_EQ(metrics().ws_too_big_closes, 1u);
}

TEST_F(WebSocketServerTest, ClientThatNeverReadsIsClosedAsTooSlow) {
  ServerOptions o = testOptions();
  o.ws_max_queue_messages = 8;
  startServer(o);
  WsClient c;
  ASSERT_FALSE(c.connect(port()));
  // 400 x 64 KiB = 25 MiB: far more than the socket buffers plus 8 queued messages.
  ASSERT_FALSE(c.write("flood:400:65536"));
  ASSERT_TRUE(waitFor([&] { return metrics().slow_client_closes == 1; })) << "never declared too slow";
  EXPECT_GE(metrics().ws_queue_depth_max, 8u);
  std::size_t received = 0;
  EXPECT_EQ(c.readUntilClosed(&received), 1008);
  EXPECT_EQ(std::string(c.ws.reason().reason.c_str()), "client is too slow");
  EXPECT_LT(received, 400u);
  ASSERT_TRUE(waitFor([&] { return ws_->closeInfos().size() == 1; }));
  EXPECT_EQ(ws_->closeInfos()[0].code, 1008);
}

// A client slower than its frames: while one message is on the wire (64 MiB, more than the
// loopback socket buffers take, so its write stays in flight until the client reads), 50 frame
// groups come; each replaces the one queued before it, so the client then gets the first message,
// the newest group alone (both of its messages, in order) and the marker queued after it.
TEST_F(WebSocketServerTest, FramesForASlowReaderAreReplacedByTheNewestNotQueued) {
  ServerOptions o = testOptions();
  o.ws_max_queue_bytes = size_t{256} << 20;
  startServer(o);
  WsClient c;
  ASSERT_FALSE(c.connect(port()));
  ASSERT_FALSE(c.write("latest:50:67108864"));
  // 49 groups of 2 replaced: everything was queued (the counter is bumped on the connection's
  // strand, after the replacement).
  ASSERT_TRUE(waitFor([&] { return metrics().ws_messages_replaced == 98; })) << metrics().ws_messages_replaced;
  auto big = c.read();
  ASSERT_FALSE(big.ec) << big.ec.message();
  EXPECT_EQ(big.data.size(), size_t{64} << 20);
  auto frame = c.read(), summary = c.read(), end = c.read();
  ASSERT_FALSE(frame.ec || summary.ec || end.ec);
  EXPECT_EQ(frame.data, "frame 50");
  EXPECT_TRUE(frame.binary);
  EXPECT_EQ(summary.data, "summary 50");
  EXPECT_FALSE(summary.binary);
  EXPECT_EQ(end.data, "end");
  EXPECT_EQ(metrics().ws_queue_depth_max, 4u);  // big, the one group (2), end: never 50 groups deep
  EXPECT_EQ(metrics().slow_client_closes, 0u);
}

// The newest frame replaces the one queued, but it is held to the connection's bound all the same:
// frames that grow while the client reads nothing (the 64 MiB message on the wire) close it as too
// slow once the queue would pass ws_max_queue_bytes, instead of holding ever larger frames.
TEST_F(WebSocketServerTest, ReplacingFramesCannotGrowTheQueuePastItsBound) {
  ServerOptions o = testOptions();
  o.ws_max_queue_bytes = (size_t{64} << 20) + (size_t{4} << 20);  // the message on the wire + 4 MiB
  startServer(o);
  WsClient c;
  ASSERT_FALSE(c.connect(port()));
  // Frames of 0.5, 1, 1.5, ... 10 MiB: the 9th (4.5 MiB) is over the bound.
  ASSERT_FALSE(c.write("latest:20:67108864:524288"));
  ASSERT_TRUE(waitFor([&] { return metrics().slow_client_closes == 1; })) << "the growing frames were all held";
  std::size_t received = 0;
  EXPECT_EQ(c.readUntilClosed(&received), 1008);
  EXPECT_EQ(std::string(c.ws.reason().reason.c_str()), "client is too slow");
  EXPECT_LT(metrics().ws_messages_replaced, 16u) << "replaced past the bound";
  EXPECT_TRUE(waitFor([&] { return metrics().ws_queued_bytes == 0; })) << "the budget is given back";
}

TEST_F(WebSocketServerTest, ClientThatReadsGetsEveryFloodMessage) {
  ServerOptions o = testOptions();
  o.ws_max_queue_messages = 100000;  // the bound is what makes the previous test close, not the flood
  startServer(o);
  WsClient c;
  ASSERT_FALSE(c.connect(port()));
  ASSERT_FALSE(c.write("flood:400:65536"));
  for (int i = 0; i < 400; ++i) {
    auto m = c.read();
    ASSERT_FALSE(m.ec) << i << ": " << m.ec.message();
    ASSERT_EQ(m.data.size(), 65536u);
  }
  EXPECT_EQ(metrics().slow_client_closes, 0u);
}

TEST_F(WebSocketServerTest, RateLimitDropsExcessMessagesAndTellsTheHandler) {
  ServerOptions o = testOptions();
  o.ws_messages_per_second = 1;  // 1/s refill: over the ~100 ms this test takes at most one more
  o.ws_message_burst = 5;
  o.ws_rate_limit_action = RateLimitAction::kDrop;
  startServer(o);
  WsClient c;
  ASSERT_FALSE(c.connect(port()));
  for (int i = 0; i < 50; ++i) ASSERT_FALSE(c.write("m" + std::to_string(i)));
  int echoes = 0, limited = 0;
  for (int i = 0; i < 50; ++i) {
    auto m = c.read();
    ASSERT_FALSE(m.ec) << i << ": " << m.ec.message();
    if (m.data == "rate-limited") {
      ++limited;
    } else {
      EXPECT_EQ(m.data, "m" + std::to_string(echoes)) << "the first messages pass, in order";
      ++echoes;
    }
  }
  EXPECT_GE(echoes, 5);
  EXPECT_LE(echoes, 6);
  EXPECT_EQ(limited, 50 - echoes);
  EXPECT_EQ(metrics().rate_limited_messages, static_cast<std::uint64_t>(limited));
}

TEST_F(WebSocketServerTest, RateLimitCanCloseWith1008) {
  ServerOptions o = testOptions();
  o.ws_messages_per_second = 1;
  o.ws_message_burst = 3;
  o.ws_rate_limit_action = RateLimitAction::kClose;
  startServer(o);
  WsClient c;
  ASSERT_FALSE(c.connect(port()));
  for (int i = 0; i < 10; ++i) ASSERT_FALSE(c.write("m" + std::to_string(i)));
  std::size_t echoes = 0;
  EXPECT_EQ(c.readUntilClosed(&echoes), 1008);
  EXPECT_EQ(std::string(c.ws.reason().reason.c_str()), "rate limit exceeded");
  EXPECT_GE(echoes, 3u);
  EXPECT_LE(echoes, 4u);
}

TEST_F(WebSocketServerTest, ThrowingHandlerClosesOnlyThatConnectionWith1011) {
  startServer(testOptions());
  WsClient bad, good;
  ASSERT_FALSE(bad.connect(port()));
  ASSERT_FALSE(good.connect(port()));
  ASSERT_FALSE(bad.write("throw"));
  EXPECT_EQ(bad.readUntilClosed(), 1011);
  EXPECT_EQ(metrics().handler_errors, 1u);
  ASSERT_FALSE(good.write("still here"));
  auto m = good.read();
  ASSERT_FALSE(m.ec);
  EXPECT_EQ(m.data, "still here");
}

TEST_F(WebSocketServerTest, StopSendsQueuedMessagesThenGoingAway) {
  startServer(testOptions());
  WsClient a, b;
  ASSERT_FALSE(a.connect(port()));
  ASSERT_FALSE(b.connect(port()));
  ASSERT_TRUE(waitFor([&] { return ws_->opens == 2; }));
  ASSERT_FALSE(a.write("flood:200:65536"));  // 12.5 MiB: more than the socket buffers hold
  ASSERT_TRUE(waitFor([&] { return ws_->floods_done == 1; }));
  // Most of the 200 messages are still queued (the client has not read any); stop() must still
  // deliver them before its close frame.
  auto stopped = std::async(std::launch::async, [&] { server_->stop(); });
  std::size_t received = 0;
  EXPECT_EQ(a.readUntilClosed(&received), 1001);
  EXPECT_EQ(received, 200u);
  EXPECT_EQ(b.readUntilClosed(), 1001);
  stopped.get();
  const auto infos = ws_->closeInfos();  // stop() returns after every onClose ran
  ASSERT_EQ(infos.size(), 2u);
  for (const auto& info : infos) EXPECT_EQ(info.code, 1001);
  EXPECT_EQ(metrics().open_connections, 0u);
}

TEST_F(WebSocketServerTest, FiftyConcurrentClientsGetAllTheirEchoes) {
  ServerOptions o = testOptions();
  startServer(o);
  const std::uint16_t p = port();
  std::vector<std::future<int>> clients;
  for (int k = 0; k < 50; ++k) {
    clients.push_back(std::async(std::launch::async, [p, k] {
      WsClient c;
      if (c.connect(p)) return -1;
      for (int i = 0; i < 100; ++i)
        if (c.write(std::to_string(k) + ":" + std::to_string(i))) return -2;
      int good = 0;
      for (int i = 0; i < 100; ++i) {
        auto m = c.read();
        if (m.ec) return -3;
        if (m.data == std::to_string(k) + ":" + std::to_string(i)) ++good;
      }
      c.close();
      return good;
    }));
  }
  // Every read has the client's deadline, so a stall fails here; how fast it goes is
  // bench/server_transport_bench's BM_FiftyWebSocketClientsEcho.
  for (int k = 0; k < 50; ++k) EXPECT_EQ(clients[k].get(), 100) << "client " << k;
  EXPECT_EQ(metrics().total_websockets, 50u);
  EXPECT_EQ(metrics().ws_messages_in, 5000u);
}

TEST_F(WebSocketServerTest, HandlersRunOnWorkersAndLeaveTheIoThreadFree) {
  ServerOptions o = testOptions();
  o.io_threads = 1;
  o.worker_threads = 3;
  startServer(o);
  // Three connections each send "hold": all three handlers are inside at once (one per worker),
  // and meanwhile the transport still answers /healthz, which it does on its single I/O thread:
  // no handler is holding that thread.
  struct Release {
    EchoWs& ws;
    ~Release() { ws.release(); }  // also when an assertion returns early
  } release{*ws_};
  std::vector<std::unique_ptr<WsClient>> held;
  for (int k = 0; k < 3; ++k) {
    held.push_back(std::make_unique<WsClient>());
    ASSERT_FALSE(held.back()->connect(port()));
    ASSERT_FALSE(held.back()->write("hold"));
  }
  ASSERT_TRUE(ws_->waitHolding(3, 5000ms)) << "the three handlers never ran at once";
  HttpClient probe(port());
  auto live = probe.request(http::verb::get, "/healthz");
  ASSERT_FALSE(probe.error) << "the I/O thread did not answer while every worker was busy: " << probe.error.message();
  EXPECT_EQ(live.result(), http::status::ok);
  ws_->release();
  for (auto& c : held) {
    auto m = c->read();
    ASSERT_FALSE(m.ec) << m.ec.message();
    EXPECT_EQ(m.data, "held");
  }
}

TEST_F(WebSocketServerTest, HttpStillServedOnTheSamePortAndConnectionsCountedBoth) {
  startServer(testOptions());
  WsClient w;
  ASSERT_FALSE(w.connect(port()));
  HttpClient h(port());
  auto res = h.request(http::verb::get, "/x");
  ASSERT_FALSE(h.error);
  EXPECT_EQ(res.body(), "http");
  EXPECT_EQ(metrics().open_connections, 2u);
  EXPECT_TRUE(waitFor([&] { return metrics().open_websockets == 1; }));
}

TEST(SubprotocolNegotiation, FollowsThePolicy) {
  Request req{http::verb::get, "/ws", 11};
  EXPECT_TRUE(negotiateSubprotocol(req, "flexistickers.v1").accepted());
  EXPECT_EQ(negotiateSubprotocol(req, "flexistickers.v1", /*required=*/true).status, http::status::bad_request);
  req.set(http::field::sec_websocket_protocol, " a ,flexistickers.v1");
  req.insert(http::field::sec_websocket_protocol, "b");
  EXPECT_EQ(offeredSubprotocols(req), (std::vector<std::string>{"a", "flexistickers.v1", "b"}));
  auto d = negotiateSubprotocol(req, "flexistickers.v1");
  EXPECT_TRUE(d.accepted());
  EXPECT_EQ(d.subprotocol, "flexistickers.v1");
  req.set(http::field::sec_websocket_protocol, "flexistickers.v2");
  EXPECT_EQ(negotiateSubprotocol(req, "flexistickers.v1").status, http::status::bad_request);
}

}  // namespace
}  // namespace flexi::server
