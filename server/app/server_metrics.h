#pragma once
// GET /metrics: the application's counters and the transport's, as Prometheus text (version
// 0.0.4). The counters are bumped by the routes (Api) and read here; the paint-time histogram
// takes the frames painted since the last scrape from the SessionManager.

#include <atomic>
#include <cstdint>
#include <functional>
#include <mutex>
#include <vector>

#include "server/app/session_manager.h"
#include "server/transport/handler.h"
#include "server/transport/server.h"

namespace flexi::server {

class ServerMetrics {
 public:
  std::atomic<std::uint64_t> requests{0};  // HTTP requests handled by the application
  std::atomic<std::uint64_t> errors{0};    // of those, answered with a status >= 400
  std::atomic<std::uint64_t> edits{0};     // edits applied through REST

  /// The exposition of every metric; `transport` may be empty (then only the application's).
  /// Thread-safe.
  Response render(const Request& req, SessionManager& sessions,
                  const std::function<TransportMetricsSnapshot()>& transport);

 private:
  std::mutex mu_;  // the paint-time histogram, cumulative since start
  std::vector<std::uint64_t> buckets_ = std::vector<std::uint64_t>(8, 0);
  std::uint64_t count_ = 0;
  double sum_ = 0;
};

}  // namespace flexi::server
