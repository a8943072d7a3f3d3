// The transport's HTTP side over real sockets on 127.0.0.1 (ephemeral ports).
#include "server/transport/server.h"
#include "server/transport/static_files.h"
#include "tests/server/transport/test_clients.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <future>
#include <mutex>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <csignal>
#include <unistd.h>

namespace flexi::server {
namespace {

using namespace test;

/// GET -> the target as body; POST -> the request body; /slow sleeps 200 ms; /throw throws;
/// /hold waits until release() (at most 10 s), counting the handlers inside at once and the
/// threads they run on.
struct EchoApp {
  std::atomic<int> slow_started{0};

  std::mutex hold_mu;
  std::condition_variable hold_cv;
  int inside = 0, max_inside = 0;  // /hold handlers now, and at most at once
  bool released = false;
  std::set<std::thread::id> hold_threads;

  /// Waits until `n` /hold handlers are inside at once (at most `timeout`).
  bool waitInside(int n, std::chrono::milliseconds timeout) {
    std::unique_lock lock(hold_mu);
    return hold_cv.wait_for(lock, timeout, [&] { return inside >= n; });
  }
  void release() {
    std::lock_guard lock(hold_mu);
    released = true;
    hold_cv.notify_all();
  }

  HttpHandler handler() {
    return [this](Request req) -> HttpResponse {
      const std::string target(req.target());
      if (target == "/hold") {
        std::unique_lock lock(hold_mu);
        max_inside = std::max(max_inside, ++inside);
        hold_threads.insert(std::this_thread::get_id());
        hold_cv.notify_all();
        hold_cv.wait_for(lock, 10s, [&] { return released; });
        --inside;
        return makeTextResponse(req, http::status::ok, "held");
      }
      if (target == "/slow") {
        ++slow_started;
        std::this_thread::sleep_for(200ms);
        return makeTextResponse(req, http::status::ok, "slow done");
      }
      if (target == "/throw") throw std::runtime_error("handler bug");
      if (req.method() == http::verb::post) return makeTextResponse(req, http::status::ok, req.body());
      return makeTextResponse(req, http::status::ok, target);
    };
  }
};

ServerOptions testOptions() {
  ServerOptions o;
  o.port = 0;
  o.io_threads = 1;
  o.worker_threads = 2;
  o.drain_timeout = 3000ms;
  o.linger_timeout = 300ms;
  return o;
}

class HttpServerTest : public ::testing::Test {
 protected:
  void startServer(ServerOptions options) {
    server_ = std::make_unique<Server>(std::move(options), app_.handler());
    Status st = server_->start();
    ASSERT_TRUE(st.isOk()) << st.toString();
    ASSERT_NE(server_->port(), 0);
  }
  std::uint16_t port() const { return server_->port(); }
  TransportMetricsSnapshot metrics() const { return server_->metrics(); }

  EchoApp app_;
  std::unique_ptr<Server> server_;
};

TEST_F(HttpServerTest, EchoesGetTargetAndPostBody) {
  startServer(testOptions());
  HttpClient c(port());
  ASSERT_FALSE(c.connect_error) << c.connect_error.message();
  auto res = c.request(http::verb::get, "/hello?x=1");
  ASSERT_FALSE(c.error) << c.error.message();
  EXPECT_EQ(res.result(), http::status::ok);
  EXPECT_EQ(res.body(), "/hello?x=1");
  EXPECT_EQ(res[http::field::content_length], "10");

  auto post = c.request(http::verb::post, "/echo", std::string(5000, 'z') + "end");
  ASSERT_FALSE(c.error) << c.error.message();
  EXPECT_EQ(post.result(), http::status::ok);
  EXPECT_EQ(post.body(), std::string(5000, 'z') + "end");
}

// /healthz on a kept-alive HTTP/1.1 connection is written from constant bytes: they must be
// exactly what the general path serializes (makeTextResponse, Cache-Control, keep-alive), the
// connection must stay usable after it, and HEAD must get the same header without the body.
TEST_F(HttpServerTest, LivenessFastPathWritesWhatTheGeneralPathWould) {
  startServer(testOptions());
  Request like{http::verb::get, "/healthz", 11};
  like.keep_alive(true);
  Response expected = makeTextResponse(like, http::status::ok, "ok\n");
  expected.set(http::field::cache_control, "no-store");
  std::ostringstream serialized;
  serialized << expected;
  const std::string want = serialized.str();
  HttpClient c(port());
  ASSERT_FALSE(c.connect_error);
  for (int round = 0; round < 2; ++round) {  // twice on one connection: it stays open
    ASSERT_FALSE(c.writeRaw("GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n"));
    std::string got;
    while (got.size() < want.size()) {
      char data[512];
      error_code ec;
      const std::size_t n = c.stream.socket().read_some(net::buffer(data), ec);
      ASSERT_FALSE(ec) << ec.message();
      got.append(data, n);
    }
    EXPECT_EQ(got, want) << "round " << round;
  }
  auto head = c.request(http::verb::head, "/healthz");
  ASSERT_FALSE(c.error) << c.error.message();
  EXPECT_EQ(head.result(), http::status::ok);
  EXPECT_EQ(head[http::field::content_length], "3");
  EXPECT_EQ(head[http::field::cache_control], "no-store");
  EXPECT_TRUE(head.body().empty());
  auto after = c.request(http::verb::get, "/after-head");  // the HEAD answer had no body to skip
  ASSERT_FALSE(c.error) << c.error.message();
  EXPECT_EQ(after.body(), "/after-head");
  // HTTP/1.0 and Connection: close take the general path, which closes.
  HttpClient closing(port());
  auto last = closing.request(http::verb::get, "/healthz", {}, false);
  ASSERT_FALSE(closing.error) << closing.error.message();
  EXPECT_EQ(last.body(), "ok\n");
  EXPECT_FALSE(last.keep_alive());
  EXPECT_TRUE(closing.closedByServer());
}

TEST_F(HttpServerTest, KeepAliveServesSeveralRequestsOnOneConnection) {
  startServer(testOptions());
  HttpClient c(port());
  for (int i = 0; i < 5; ++i) {
    auto res = c.request(http::verb::get, "/r" + std::to_string(i));
    ASSERT_FALSE(c.error) << "request " << i << ": " << c.error.message();
    EXPECT_EQ(res.body(), "/r" + std::to_string(i));
    EXPECT_TRUE(res.keep_alive());
  }
  EXPECT_EQ(metrics().total_connections, 1u);
  EXPECT_EQ(metrics().total_requests, 5u);
  // Connection: close from the client: answered, then the server closes.
  auto last = c.request(http::verb::get, "/last", {}, /*keep_alive=*/false);
  ASSERT_FALSE(c.error);
  EXPECT_FALSE(last.keep_alive());
  EXPECT_TRUE(c.closedByServer());
}

TEST_F(HttpServerTest, BodyOverLimitGets413AndTheServerServesTheNextConnection) {
  ServerOptions o = testOptions();
  o.max_body_bytes = 1024;
  startServer(o);
  {
    HttpClient c(port());
    auto ok = c.request(http::verb::post, "/echo", std::string(1024, 'a'));  // exactly the limit
    ASSERT_FALSE(c.error);
    EXPECT_EQ(ok.result(), http::status::ok);
    auto res = c.request(http::verb::post, "/echo", std::string(4096, 'a'));
    ASSERT_FALSE(c.error) << c.error.message();
    EXPECT_EQ(res.result(), http::status::payload_too_large);
    EXPECT_EQ(res[http::field::content_type], "application/problem+json");
    EXPECT_NE(res.body().find("\"status\":413"), std::string::npos) << res.body();
    EXPECT_FALSE(res.keep_alive());
    EXPECT_TRUE(c.closedByServer());
  }
  EXPECT_EQ(metrics().rejected_413, 1u);
  HttpClient next(port());
  auto res = next.request(http::verb::get, "/after");
  ASSERT_FALSE(next.error) << next.error.message();
  EXPECT_EQ(res.body(), "/after");
}

TEST_F(HttpServerTest, MalformedRequestsGet400AndHugeHeaders431) {
  ServerOptions o = testOptions();
  o.max_header_bytes = 2048;
  startServer(o);
  for (const std::string& raw : {std::string("NOT HTTP AT ALL\r\n\r\n"), std::string("GET / HTTP/1.1\r\nBad Header\r\n\r\n"),
                                std::string("GET / HTTP/1.1\r\nContent-Length: -5\r\n\r\n")}) {
    HttpClient c(port());
    ASSERT_FALSE(c.writeRaw(raw));
    http::response<http::string_body> res;
    ASSERT_FALSE(c.read(res)) << raw;
    EXPECT_EQ(res.result(), http::status::bad_request) << raw;
    EXPECT_TRUE(c.closedByServer());
  }
  EXPECT_EQ(metrics().rejected_400, 3u);
  {
    HttpClient c(port());
    ASSERT_FALSE(c.writeRaw("GET / HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(4000, 'b') + "\r\n\r\n"));
    http::response<http::string_body> res;
    ASSERT_FALSE(c.read(res));
    EXPECT_EQ(res.result(), http::status::request_header_fields_too_large);
  }
  HttpClient c(port());
  auto res = c.request(http::verb::get, "/alive");
  ASSERT_FALSE(c.error);
  EXPECT_EQ(res.body(), "/alive");
}

TEST_F(HttpServerTest, SlowHeaderClientGets408AndIsDropped) {
  ServerOptions o = testOptions();
  o.header_timeout = 300ms;
  startServer(o);
  HttpClient c(port());
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_FALSE(c.writeRaw("GET /slowloris HTTP/1.1\r\nHost: x\r\nX-A: "));  // never finishes the header
  http::response<http::string_body> res;
  ASSERT_FALSE(c.read(res)) << "expected a 408 answer";
  const auto elapsed = std::chrono::steady_clock::now() - t0;
  EXPECT_EQ(res.result(), http::status::request_timeout);
  EXPECT_TRUE(c.closedByServer());
  EXPECT_GE(elapsed, 250ms);
  EXPECT_LT(elapsed, 2000ms);
  EXPECT_EQ(metrics().rejected_408, 1u);

  // An idle connection (nothing sent) is closed after the same time, without an answer.
  HttpClient idle(port());
  std::string extra;
  EXPECT_TRUE(idle.closedByServer(&extra));
  EXPECT_EQ(extra, "");
  EXPECT_EQ(metrics().rejected_408, 1u);
}

TEST_F(HttpServerTest, ConnectionsBeyondTheLimitGet503) {
  ServerOptions o = testOptions();
  o.max_connections = 2;
  startServer(o);
  HttpClient a(port()), b(port());
  a.request(http::verb::get, "/a");
  b.request(http::verb::get, "/b");
  ASSERT_FALSE(a.error);
  ASSERT_FALSE(b.error);
  ASSERT_EQ(metrics().open_connections, 2u);
  {
    HttpClient c(port());
    auto res = c.request(http::verb::get, "/c");
    ASSERT_FALSE(c.error) << c.error.message();
    EXPECT_EQ(res.result(), http::status::service_unavailable);
    EXPECT_TRUE(c.closedByServer());
  }
  EXPECT_EQ(metrics().rejected_503, 1u);
  // Free a slot: a new connection is served again.
  a.stream.close();
  ASSERT_TRUE(waitFor([&] { return metrics().open_connections == 1; }));
  HttpClient d(port());
  auto res = d.request(http::verb::get, "/d");
  ASSERT_FALSE(d.error);
  EXPECT_EQ(res.result(), http::status::ok);
}

TEST_F(HttpServerTest, ThrowingHandlerGives500AndTheServerLivesOn) {
  startServer(testOptions());
  HttpClient c(port());
  auto res = c.request(http::verb::get, "/throw");
  ASSERT_FALSE(c.error) << c.error.message();
  EXPECT_EQ(res.result(), http::status::internal_server_error);
  EXPECT_EQ(metrics().handler_errors, 1u);
  HttpClient next(port());
  auto ok = next.request(http::verb::get, "/fine");
  ASSERT_FALSE(next.error);
  EXPECT_EQ(ok.body(), "/fine");
}

TEST_F(HttpServerTest, HandlersRunOnWorkerThreadsInParallel) {
  ServerOptions o = testOptions();  // one I/O thread
  o.worker_threads = 4;
  startServer(o);
  // Four requests on four connections, each handler held until all four are inside at once: they
  // run in parallel, on four threads. Meanwhile the transport answers /healthz, which it does on
  // its single I/O thread: no handler is holding that thread.
  struct Release {
    EchoApp& app;
    ~Release() { app.release(); }  // also when an assertion returns early
  } release{app_};
  std::vector<std::future<std::pair<error_code, std::string>>> results;
  for (int i = 0; i < 4; ++i)
    results.push_back(std::async(std::launch::async, [&] {
      HttpClient c(port());
      auto res = c.request(http::verb::get, "/hold");
      return std::make_pair(c.error, res.body());
    }));
  ASSERT_TRUE(app_.waitInside(4, 5000ms)) << "the four handlers never ran at once (at most " << [&] {
    std::lock_guard lock(app_.hold_mu);
    return app_.max_inside;
  }() << ")";
  HttpClient probe(port());
  auto live = probe.request(http::verb::get, "/healthz");
  ASSERT_FALSE(probe.error) << "the I/O thread did not answer while the handlers ran: " << probe.error.message();
  EXPECT_EQ(live.result(), http::status::ok);
  app_.release();
  for (auto& r : results) {
    auto [ec, body] = r.get();
    EXPECT_FALSE(ec) << ec.message();
    EXPECT_EQ(body, "held");
  }
  std::lock_guard lock(app_.hold_mu);
  EXPECT_EQ(app_.max_inside, 4);
  EXPECT_EQ(app_.hold_threads.size(), 4u);
}

TEST_F(HttpServerTest, StopDeliversTheResponseBeingComputed) {
  startServer(testOptions());
  const std::uint16_t p = port();
  auto client = std::async(std::launch::async, [p] {
    HttpClient c(p);
    auto res = c.request(http::verb::get, "/slow");
    return std::make_pair(c.error, res);
  });
  ASSERT_TRUE(waitFor([&] { return app_.slow_started == 1; }));
  const auto t0 = std::chrono::steady_clock::now();
  server_->stop();  // while the handler sleeps
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 2000ms);
  auto [ec, res] = client.get();
  ASSERT_FALSE(ec) << ec.message();
  EXPECT_EQ(res.result(), http::status::ok);
  EXPECT_EQ(res.body(), "slow done");
  EXPECT_FALSE(res.keep_alive());
  HttpClient after(p);
  EXPECT_TRUE(after.connect_error);  // no longer listening
}

TEST_F(HttpServerTest, StopClosesIdleKeepAliveConnectionsAtOnce) {
  startServer(testOptions());  // header_timeout 10 s: only stop() can end the idle connection soon
  HttpClient c(port());
  c.request(http::verb::get, "/first");
  ASSERT_FALSE(c.error);
  const auto t0 = std::chrono::steady_clock::now();
  server_->stop();
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1000ms);
  EXPECT_TRUE(c.closedByServer());
  EXPECT_EQ(metrics().open_connections, 0u);
}

TEST_F(HttpServerTest, ExpectContinueGets100BeforeTheBody) {
  startServer(testOptions());
  HttpClient c(port());
  ASSERT_FALSE(c.writeRaw("POST /echo HTTP/1.1\r\nHost: x\r\nContent-Length: 5\r\nExpect: 100-continue\r\n\r\n"));
  http::response<http::string_body> interim;
  ASSERT_FALSE(c.read(interim));
  EXPECT_EQ(interim.result(), http::status::continue_);
  ASSERT_FALSE(c.writeRaw("hello"));
  http::response<http::string_body> res;
  ASSERT_FALSE(c.read(res));
  EXPECT_EQ(res.result(), http::status::ok);
  EXPECT_EQ(res.body(), "hello");
}

TEST_F(HttpServerTest, SignalsAndRequestStopWakeWait) {
  startServer(testOptions());
  server_->stopOnSignals();
  auto waiter = std::async(std::launch::async, [&] { server_->wait(); });
  EXPECT_EQ(waiter.wait_for(50ms), std::future_status::timeout);
  ASSERT_EQ(::kill(::getpid(), SIGTERM), 0);  // caught by the server's signal_set, not fatal
  ASSERT_EQ(waiter.wait_for(2000ms), std::future_status::ready);
  server_->stop();

  Server other(testOptions(), app_.handler());
  ASSERT_TRUE(other.start().isOk());
  auto waiter2 = std::async(std::launch::async, [&] { other.wait(); });
  other.requestStop();
  EXPECT_EQ(waiter2.wait_for(2000ms), std::future_status::ready);
}

TEST_F(HttpServerTest, StartReportsAddressInUseAndUnusableAddresses) {
  startServer(testOptions());
  ServerOptions o = testOptions();
  o.port = port();
  Server second(o, app_.handler());
  Status st = second.start();
  EXPECT_FALSE(st.isOk());
  EXPECT_NE(st.message().find("in use"), std::string::npos) << st.message();
  EXPECT_NE(st.message().find(std::to_string(port())), std::string::npos) << st.message();

  ServerOptions bad = testOptions();
  bad.host = "192.0.2.1";  // TEST-NET-1: not an address of this machine
  Server third(bad, app_.handler());
  st = third.start();
  EXPECT_FALSE(st.isOk());
  EXPECT_NE(st.message().find("192.0.2.1"), std::string::npos) << st.message();

  EXPECT_EQ(server_->start().code(), StatusCode::kFailedPrecondition);  // single use
}

TEST_F(HttpServerTest, ServesStaticFilesAsFileBodies) {
  namespace fs = std::filesystem;
  const fs::path root = fs::temp_directory_path() / ("flexi_static_http_" + std::to_string(::getpid()));
  fs::create_directories(root);
  const std::string js(100000, 'j');
  std::ofstream(root / "app.js") << js;
  Expected<StaticFiles> files = StaticFiles::open(root);
  ASSERT_TRUE(files) << files.status().toString();
  server_ = std::make_unique<Server>(testOptions(), [&](Request req) { return files->serve(req); });
  ASSERT_TRUE(server_->start().isOk());
  HttpClient c(port());
  auto res = c.request(http::verb::get, "/app.js");
  ASSERT_FALSE(c.error) << c.error.message();
  EXPECT_EQ(res.result(), http::status::ok);
  EXPECT_EQ(res[http::field::content_type], "text/javascript; charset=utf-8");
  EXPECT_EQ(res.body(), js);
  auto head = c.request(http::verb::head, "/app.js");
  ASSERT_FALSE(c.error) << c.error.message();
  EXPECT_EQ(head[http::field::content_length], std::to_string(js.size()));
  auto missing = c.request(http::verb::get, "/nope.js");
  ASSERT_FALSE(c.error);
  EXPECT_EQ(missing.result(), http::status::not_found);
  server_.reset();
  fs::remove_all(root);
}

}  // namespace
}  // namespace flexi::server
