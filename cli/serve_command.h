#pragma once
// `flexistickers serve`: the product's main job. One process, one port: the REST API, the
// WebSocket protocol and the web client's files (server/app/api.h), sessions journaled in the
// embedded SQLite store under --data or in PostgreSQL with --store (server/store), a demo session
// on the first start.

#include <optional>
#include <string>
#include <vector>

namespace flexi::cli {

struct ServeArgs {
  std::string host = "127.0.0.1";
  int port = 8080;
  std::string data = "flexistickers-data";  // the store's directory
  std::string store;                        // "" = SQLite in `data`; postgresql://... = PostgreSQL
  std::string node_id;                      // lease owner id; "" = "local" (SQLite), hostname-pid (PostgreSQL)
  double lease_seconds = 10;                // how long a session's lease lasts (renewed every third of it)
  std::string web;                          // web client files ("" = the build's web_client/dist if any)
  std::string token;                        // bearer token for /v1 ("" = none)
  std::vector<std::string> origins;         // allowed WebSocket Origins ("" = any)
  std::string renderer = "auto";
  int atlas_size = 1024;
  int workers = 4;
  int render_threads = 0;                      // painters (0 = one per hardware thread)
  long long max_upload_bytes = 256LL << 20;
  long long max_faces = 2'000'000;
  int max_sessions = 64;
  double messages_per_second = 200;
  bool no_demo = false;
  std::string session_ttl = "0";               // idle sessions older than this are deleted ("0" = never)
  long long snapshot_every = 1000;             // a session snapshot every this many revisions (0 = not by count)
  long long snapshot_tail_bytes = 1LL << 20;   // ... or once the journal since the last one is this big (0 = not by size)
  int max_connections_per_address = 256;       // 0 = unlimited
  int max_websockets_per_address = 128;        // 0 = unlimited
  std::vector<std::string> trusted_proxies;    // balancer addresses (X-Forwarded-For trusted from them)
  long long max_ws_queued_bytes = 256LL << 20;  // all WebSocket outbound queues together; 0 = unlimited
  double shutdown_delay = 0;                   // after SIGTERM, seconds of /readyz 503 before the drain
  double drain_timeout = 10;                   // seconds for answers and queued frames to go out
};

int runServe(const ServeArgs& args);

/// "90", "90s", "15m", "12h", "30d" → seconds; nullopt for anything else (negative, junk, overflow).
std::optional<long long> parseDurationSeconds(const std::string& text);

}  // namespace flexi::cli
