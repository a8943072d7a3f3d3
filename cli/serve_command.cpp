#include "cli/serve_command.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>

#include <unistd.h>

#include "server/app/api.h"
#include "server/app/demo_session.h"
#include "server/store/postgres_store.h"
#include "server/store/sqlite_store.h"
#include "server/transport/server.h"

namespace flexi::cli {

namespace {

// <prefix>/share/flexistickers when this executable runs from an install (<prefix>/bin), else empty:
// an installed server serves its own web client and OpenAPI document, wherever the prefix is.
std::filesystem::path installedDataDir() {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::path prefix = fs::read_symlink("/proc/self/exe", ec).parent_path();
  if (ec) return {};
  for (const auto& part : fs::path(FLEXI_INSTALL_BINDIR_RELATIVE)) {
    (void)part;
    prefix = prefix.parent_path();
  }
  const fs::path data = prefix / FLEXI_INSTALL_DATADIR_RELATIVE;
  return fs::is_directory(data, ec) ? data : fs::path();
}

}  // namespace

std::optional<long long> parseDurationSeconds(const std::string& text) {
  if (text.empty() || text.size() > 12) return std::nullopt;
  long long unit = 1;
  std::string digits = text;
  switch (text.back()) {
    case 's': unit = 1; digits.pop_back(); break;
    case 'm': unit = 60; digits.pop_back(); break;
    case 'h': unit = 3600; digits.pop_back(); break;
    case 'd': unit = 86400; digits.pop_back(); break;
    default: break;
  }
  if (digits.empty() || digits.find_first_not_of("0123456789") != std::string::npos) return std::nullopt;
  return std::stoll(digits) * unit;  // at most 11 digits × 86400: no overflow
}

int runServe(const ServeArgs& a) {
  auto fail = [](const std::string& m) {
    std::fprintf(stderr, "flexistickers: error: %s\n", m.c_str());
    return 1;
  };
  if (a.port < 0 || a.port > 65535) return fail("--port must be 0..65535");
  auto kind = render::parseRendererKind(a.renderer);
  if (!kind) return fail("--renderer: " + kind.status().message());
  // --store postgresql://... selects the shared store; without it, SQLite in --data.
  std::shared_ptr<server::SessionStore> store;
  std::string store_description;
  if (!a.store.empty()) {
    if (!server::isPostgresConninfo(a.store))
      return fail("--store: expected a PostgreSQL URI, postgresql://user@host:port/db (or none for SQLite in --data)");
    store_description = server::describeConninfo(a.store);
    auto opened = server::openPostgresStore(a.store);
    if (!opened) return fail("--store " + store_description + ": " + opened.status().message());
    store = std::move(opened).value();
  } else {
    store_description = a.data;
    auto opened = server::openSqliteStore(a.data);
    if (!opened) return fail("--data " + a.data + ": " + opened.status().message());
    store = std::move(opened).value();
  }

  server::ManagerOptions mo;
  mo.texturing.atlas_size = a.atlas_size;
  mo.texturing.renderer.kind = *kind;
  mo.max_mesh_faces = a.max_faces;
  mo.max_live_sessions = static_cast<size_t>(std::max(1, a.max_sessions));
  if (a.render_threads < 0) return fail("--render-threads must be >= 0 (0: one per hardware thread)");
  mo.render_threads = a.render_threads;
  const auto ttl = parseDurationSeconds(a.session_ttl);
  if (!ttl) return fail("--session-ttl: expected seconds or a duration like 90s, 15m, 12h, 30d; got \"" + a.session_ttl + "\"");
  mo.session_ttl = std::chrono::seconds(*ttl);
  if (a.snapshot_every < 0 || a.snapshot_tail_bytes < 0) return fail("--snapshot-every and --snapshot-tail-bytes must be >= 0");
  mo.snapshot_every_revisions = static_cast<uint64_t>(a.snapshot_every);
  mo.snapshot_tail_bytes = static_cast<size_t>(a.snapshot_tail_bytes);
  if (!(a.lease_seconds >= 0.1 && a.lease_seconds <= 3600)) return fail("--lease-seconds must be 0.1..3600");
  mo.lease_ttl = std::chrono::milliseconds(static_cast<int64_t>(a.lease_seconds * 1000));
  mo.node_id = a.node_id;
  if (mo.node_id.empty()) {
    // SQLite: one server per data directory, which takes its sessions back at once after a crash.
    // PostgreSQL: unique per process, unless the deployment names its nodes (StatefulSet pods).
    char host[256] = {};
    if (::gethostname(host, sizeof host - 1) != 0 || !host[0]) std::snprintf(host, sizeof host, "node");
    mo.node_id = a.store.empty() ? "local" : std::string(host) + "-" + std::to_string(::getpid());
  }
  if (mo.node_id.size() > server::kMaxNodeIdBytes) return fail("--node-id: at most 255 bytes");
  // Shared store: sessions unused here hand over to the node the balancer routes them to.
  if (!a.store.empty()) mo.handoff_idle = std::min<std::chrono::milliseconds>(std::chrono::seconds(2), mo.lease_ttl);
  if (a.max_connections_per_address < 0 || a.max_websockets_per_address < 0 || a.max_ws_queued_bytes < 0)
    return fail("the per-address limits and --max-ws-queued-bytes must be >= 0");
  server::SessionManager sessions(store, mo);

  server::ApiOptions ao;
  ao.bearer_token = a.token;
  ao.web_root = a.web;
  // Without --web: the installed web client, else the build tree's (a developer's build).
  const std::filesystem::path installed = installedDataDir();
  if (ao.web_root.empty() && !installed.empty() && std::filesystem::exists(installed / "web" / "index.html"))
    ao.web_root = (installed / "web").string();
  if (ao.web_root.empty() && std::filesystem::is_directory(FLEXI_WEB_CLIENT_DIR)) ao.web_root = FLEXI_WEB_CLIENT_DIR;
  ao.openapi_path = !installed.empty() && std::filesystem::exists(installed / "protocol" / "openapi.json")
                        ? (installed / "protocol" / "openapi.json").string()
                        : std::string(FLEXI_PROTOCOL_DIR) + "/openapi.json";

  std::string demo;
  if (!a.no_demo) {
    auto list = store->listSessions();
    if (!list) return fail("store: " + list.status().message());
    if (list->empty()) {
      auto id = server::createDemoSession(sessions);
      if (!id) return fail("demo session: " + id.status().message());
      demo = *id;
    } else {
      demo = list->front().id;
    }
  }
  ao.demo_session = demo;
  if (!demo.empty()) sessions.pin(demo);  // everybody's: neither DELETE nor --session-ttl removes it
  server::Api api(sessions, ao);

  server::ServerOptions so;
  so.host = a.host;
  so.port = static_cast<uint16_t>(a.port);
  so.worker_threads = std::max(1, a.workers);
  so.max_body_bytes = static_cast<uint64_t>(a.max_upload_bytes);
  so.allowed_origins = a.origins;
  so.ws_messages_per_second = a.messages_per_second;
  so.ws_message_burst = a.messages_per_second;
  so.max_connections_per_address = static_cast<size_t>(a.max_connections_per_address);
  so.max_websockets_per_address = static_cast<size_t>(a.max_websockets_per_address);
  so.trusted_proxies = a.trusted_proxies;
  so.ws_total_queue_bytes = static_cast<size_t>(a.max_ws_queued_bytes);
  if (!(a.shutdown_delay >= 0 && a.shutdown_delay <= 3600) || !(a.drain_timeout > 0 && a.drain_timeout <= 3600))
    return fail("--shutdown-delay must be 0..3600 and --drain-timeout 0..3600 (exclusive) seconds");
  so.drain_timeout = std::chrono::milliseconds(static_cast<int64_t>(a.drain_timeout * 1000));
  server::Server srv(
      so, [&api](server::Request r) { return api.handle(std::move(r)); }, api.webSocketHandler());
  if (Status st = srv.start(); !st) return fail(st.message());
  api.setTransportMetrics([&srv] { return srv.metrics(); });
  srv.stopOnSignals();
  const std::string base = "http://" + (a.host.find(':') != std::string::npos ? "[" + a.host + "]" : a.host) + ":" +
                           std::to_string(srv.port());
  std::fprintf(stderr, "flexistickers: serving on %s (store %s, node %s, renderer %s, %d render threads, web %s)\n",
               base.c_str(), store_description.c_str(), mo.node_id.c_str(), a.renderer.c_str(),
               sessions.options().render_threads,
               ao.web_root.empty() ? "none" : ao.web_root.c_str());
  if (!demo.empty())
    std::fprintf(stderr, "demo session: %s/?session=%s  (REST: %s/v1/sessions/%s)\n", base.c_str(), demo.c_str(),
                 base.c_str(), demo.c_str());
  std::fflush(stderr);
  srv.wait();
  if (a.shutdown_delay > 0) {
    // Still serving, but unready: the balancer (or Kubernetes' endpoints) takes this node out
    // before it stops accepting.
    std::fprintf(stderr, "flexistickers: draining (/readyz 503) for %.1f s\n", a.shutdown_delay);
    std::fflush(stderr);
    api.setDraining(true);
    std::this_thread::sleep_for(std::chrono::milliseconds(static_cast<int64_t>(a.shutdown_delay * 1000)));
  }
  std::fprintf(stderr, "flexistickers: stopping\n");
  srv.stop();
  return 0;
}

}  // namespace flexi::cli
