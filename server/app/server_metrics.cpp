#include "server/app/server_metrics.h"

#include <sstream>

namespace flexi::server {

Response ServerMetrics::render(const Request& req, SessionManager& sessions,
                               const std::function<TransportMetricsSnapshot()>& transport) {
  std::ostringstream out;
  auto counter = [&](const char* name, const char* help, uint64_t v) {
    out << "# HELP " << name << ' ' << help << "\n# TYPE " << name << " counter\n" << name << ' ' << v << '\n';
  };
  auto gauge = [&](const char* name, const char* help, double v) {
    out << "# HELP " << name << ' ' << help << "\n# TYPE " << name << " gauge\n" << name << ' ' << v << '\n';
  };
  counter("flexi_http_requests_total", "HTTP requests handled by the application", requests.load());
  counter("flexi_http_errors_total", "HTTP answers with status >= 400", errors.load());
  counter("flexi_edits_total", "edits applied through REST", edits.load());
  counter("flexi_frames_total", "atlas frames painted for WebSocket clients", sessions.framesRendered());
  gauge("flexi_live_sessions", "sessions in memory", double(sessions.liveSessions()));
  counter("flexi_leases_lost_total", "sessions unloaded because their lease was lost or could not be renewed in time",
          sessions.leasesLost());
  const SessionManager::SnapshotStats snapshots = sessions.snapshotStats();
  counter("flexi_snapshots_written_total", "session snapshots stored (bounded journals)", snapshots.written);
  counter("flexi_journal_entries_compacted_total", "journal entries deleted after a snapshot", snapshots.compacted);
  counter("flexi_snapshot_failures_total", "snapshots or compactions the store refused (nothing lost)",
          snapshots.failed);
  // Paint latency histogram (seconds): the frames since the last scrape join the cumulative buckets.
  const double bounds[8] = {0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0};
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (double s : sessions.takeRenderSeconds()) {
      for (int k = 0; k < 8; ++k)
        if (s <= bounds[k]) ++buckets_[k];
      ++count_;
      sum_ += s;
    }
    out << "# HELP flexi_paint_seconds time to sync the engine and paint one frame\n"
        << "# TYPE flexi_paint_seconds histogram\n";
    for (int k = 0; k < 8; ++k) out << "flexi_paint_seconds_bucket{le=\"" << bounds[k] << "\"} " << buckets_[k] << '\n';
    out << "flexi_paint_seconds_bucket{le=\"+Inf\"} " << count_ << '\n'
        << "flexi_paint_seconds_sum " << sum_ << '\n'
        << "flexi_paint_seconds_count " << count_ << '\n';
  }
  if (transport) {
    const TransportMetricsSnapshot t = transport();
    gauge("flexi_open_connections", "TCP connections open", double(t.open_connections));
    gauge("flexi_open_websockets", "WebSockets open", double(t.open_websockets));
    counter("flexi_transport_requests_total", "HTTP requests read", t.total_requests);
    counter("flexi_ws_messages_in_total", "WebSocket messages received", t.ws_messages_in);
    counter("flexi_ws_messages_out_total", "WebSocket messages sent", t.ws_messages_out);
    counter("flexi_ws_frames_coalesced_total", "queued frames replaced by a newer one for a slow reader",
            t.ws_messages_replaced);
    counter("flexi_slow_client_closes_total", "WebSockets closed for not reading", t.slow_client_closes);
    counter("flexi_rate_limited_messages_total", "WebSocket messages over the rate limit", t.rate_limited_messages);
    gauge("flexi_ws_queue_depth_max", "deepest outbound WebSocket queue seen", double(t.ws_queue_depth_max));
  }
  return makeTextResponse(req, http::status::ok, out.str(), "text/plain; version=0.0.4");
}

}  // namespace flexi::server
