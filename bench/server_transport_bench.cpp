// The server transport (server/transport) over real sockets on 127.0.0.1, the loads its tests
// check for correctness (tests/server/transport/server_*_test.cpp):
//   - BM_FiftyWebSocketClientsEcho: 50 WebSocket clients at once, each sending 100 messages and
//     reading their 100 echoes (2 I/O threads, 3 workers, as the WebSocket tests run);
//   - BM_FourSlowHandlersInParallel: four HTTP requests whose handler takes 200 ms, on four
//     connections with four workers: about 200 ms when the handlers run in parallel, 800 ms when not.
// Real time: the work is on the server's threads.
//
//   ninja -C build server_transport_bench && ./build/bench/server_transport_bench

#include <benchmark/benchmark.h>

#include <future>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "server/transport/server.h"
#include "tests/server/transport/test_clients.h"

namespace flexi::server {
namespace {

using namespace test;

class Echo : public WebSocketHandler {
 public:
  void onMessage(const std::shared_ptr<Connection>& conn, std::string payload, bool binary) override {
    conn->send(std::move(payload), binary);
  }
};

void BM_FiftyWebSocketClientsEcho(benchmark::State& state) {
  ServerOptions o;
  o.port = 0;
  o.io_threads = 2;
  o.worker_threads = 3;
  Server server(
      o, [](Request req) -> HttpResponse { return makeTextResponse(req, http::status::ok, "http"); },
      std::make_shared<Echo>());
  if (Status st = server.start(); !st) {
    state.SkipWithError(st.toString().c_str());
    return;
  }
  const std::uint16_t port = server.port();
  for (auto _ : state) {
    std::vector<std::future<int>> clients;
    for (int k = 0; k < 50; ++k)
      clients.push_back(std::async(std::launch::async, [port, k] {
        WsClient c;
        if (c.connect(port)) return -1;
        for (int i = 0; i < 100; ++i)
          if (c.write(std::to_string(k) + ":" + std::to_string(i))) return -2;
        int good = 0;
        for (int i = 0; i < 100; ++i) {
          auto m = c.read();
          if (m.ec) return -3;
          good += m.data == std::to_string(k) + ":" + std::to_string(i);
        }
        c.close();
        return good;
      }));
    int good = 0;
    for (auto& c : clients) good += c.get();
    if (good != 5000) state.SkipWithError("echoes were lost or out of order");
  }
  state.counters["messages/s"] =
      benchmark::Counter(5000.0 * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  server.stop();
}
BENCHMARK(BM_FiftyWebSocketClientsEcho)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_FourSlowHandlersInParallel(benchmark::State& state) {
  ServerOptions o;
  o.port = 0;
  o.io_threads = 1;
  o.worker_threads = 4;
  Server server(o, [](Request req) -> HttpResponse {
    std::this_thread::sleep_for(200ms);
    return makeTextResponse(req, http::status::ok, "slow done");
  });
  if (Status st = server.start(); !st) {
    state.SkipWithError(st.toString().c_str());
    return;
  }
  const std::uint16_t port = server.port();
  for (auto _ : state) {
    std::vector<std::future<bool>> results;
    for (int i = 0; i < 4; ++i)
      results.push_back(std::async(std::launch::async, [port] {
        HttpClient c(port);
        return c.request(http::verb::get, "/slow").result() == http::status::ok;
      }));
    bool ok = true;
    for (auto& r : results) ok = r.get() && ok;
    if (!ok) state.SkipWithError("a request failed");
  }
  server.stop();
}
BENCHMARK(BM_FourSlowHandlersInParallel)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(5);

}  // namespace
}  // namespace flexi::server

BENCHMARK_MAIN();
