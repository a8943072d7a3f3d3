#pragma once
// The application's HTTP and WebSocket surface (protocol/openapi.json, protocol/README.md): a
// request -> response router testable without sockets, and the WebSocket protocol
// `flexistickers.v1`. The transport (server/transport) calls both on its worker pool.
//
// REST (/v1, JSON; errors are RFC 9457 problem details, application/problem+json):
//   POST   /v1/sessions                         body: mesh file (?format=obj|ply|off|gltf|glb|drc);
//          ?async=1: 202 at once, the setup's progress at GET /v1/sessions/{id} (202 while building)
//          and as {"op": "progress", "stage", "fraction"} messages on the session's WebSocket
//   GET    /v1/sessions/{id}                    session description and state
//   POST   /v1/sessions/{id}/images             body: image file → {"image": id, width, height}
//   POST   /v1/sessions/{id}/edits              body: one edit (session_state.h), or undo / redo
//   POST   /v1/sessions/{id}/stickers           add_sticker fields → 201
//   PATCH  /v1/sessions/{id}/stickers/{s}       update_sticker fields
//   DELETE /v1/sessions/{id}/stickers/{s}
//   POST   /v1/sessions/{id}/stickers/{s}/constraints       {"mesh", "image"} → 201
//   PATCH  /v1/sessions/{id}/stickers/{s}/constraints/{c}   {"mesh"?, "image"?}
//   DELETE /v1/sessions/{id}/stickers/{s}/constraints/{c}
//   POST   /v1/sessions/{id}/undo | /redo
//   GET    /v1/sessions/{id}/atlas              ?format=png|jpeg &size=N (≤ the atlas size)
//   GET    /v1/sessions/{id}/model.glb          ?draco=1
//   GET    /v1/sessions/{id}/model.zip          model.obj + model.mtl + model.png
//   GET    /v1/sessions/{id}/mapping?sticker=s  T per vertex (protocol/schemas/mapping.schema.json)
//   POST   /v1/texture                          one shot, no session: multipart/form-data with
//          "mesh" (a mesh file), one or more "image" and as many "constraints" (constraint-set
//          JSON, paired in order), optional "atlas_size", "mode", "draco" → model/gltf-binary
//   GET    /v1/openapi.json, /healthz, /readyz, /metrics (Prometheus text)
// Everything else is a static file of the web client (GET/HEAD), when a web root is set.
//
// WebSocket: /v1/sessions/{id}/ws, subprotocol flexistickers.v1 (see api.cpp's header comment
// and protocol/README.md for the messages and the binary frame header).

#include <memory>
#include <optional>
#include <string>

#include "server/app/session_manager.h"
#include "server/transport/handler.h"
#include "server/transport/server.h"
#include "server/transport/static_files.h"

namespace flexi::server {

struct ApiOptions {
  std::string web_root;      // static files of the web client; empty = none
  std::string bearer_token;  // when set, /v1 requests need "Authorization: Bearer <token>" (WebSocket
                             // upgrades: that header or ?access_token=<token>)
  std::string openapi_path;  // protocol/openapi.json, served at /v1/openapi.json
  std::string demo_session;  // id answered by GET /v1/demo; empty = 404 (no demo)
};

/// WebSocket close code for "the session was deleted" (DELETE /v1/sessions/{id} or the
/// session TTL): application range 4000-4999, 4404 as in HTTP's 404. A client should not reconnect.
inline constexpr uint16_t kSessionDeletedCloseCode = 4404;

class Api {
 public:
  Api(SessionManager& sessions, ApiOptions options);
  /// Where the transport's counters come from (for /metrics); may stay unset.
  void setTransportMetrics(std::function<TransportMetricsSnapshot()> metrics) { transport_ = std::move(metrics); }

  HttpResponse handle(Request req);
  /// While draining (a stop is coming: `serve` after SIGTERM, for --shutdown-delay), /readyz
  /// answers 503 so that load balancers stop sending new clients; everything else is served.
  void setDraining(bool draining) { draining_ = draining; }
  std::shared_ptr<WebSocketHandler> webSocketHandler();

  /// The binary frame header of the WebSocket protocol (16 bytes, little endian):
  ///   [0] opcode (1 = atlas frame, 2 = mesh), [1] format (1 = PNG: full frames, RGBA with the
  ///   coverage in alpha; 2 = JPEG: preview frames during drags, RGB; 3 = GLB with Draco),
  ///   [2] flags (bit 0: preview, half resolution), [3] 0, [4..11] revision (uint64),
  ///   [12..13] width, [14..15] height (uint16; 0 for a mesh); the payload follows.
  static std::string frameHeader(uint8_t opcode, uint8_t format, uint8_t flags, uint64_t revision, int width,
                                 int height);

 private:
  Response route(const Request& req);
  Response metrics(const Request& req);
  Response textureOneShot(const Request& req);

  SessionManager& sessions_;
  ApiOptions options_;
  std::optional<StaticFiles> static_files_;
  std::string openapi_;
  std::function<TransportMetricsSnapshot()> transport_;
  std::shared_ptr<WebSocketHandler> ws_;
  std::atomic<uint64_t> requests_{0}, edits_{0}, errors_{0};
  std::atomic<bool> draining_{false};
  std::mutex hist_mu_;  // the paint-time histogram of /metrics
  std::vector<uint64_t> hist_buckets_ = std::vector<uint64_t>(8, 0);
  uint64_t hist_count_ = 0;
  double hist_sum_ = 0;
};

/// RFC 9457 problem details for a status: application/problem+json with type, title, status,
/// detail. Maps StatusCode to HTTP: parse error 400, invalid argument 422, not found 404, failed
/// precondition 409, resource exhausted 413, unimplemented 501, I/O 500.
Response problemResponse(const Request& req, const Status& status);
Response problemResponse(const Request& req, http::status code, const std::string& detail);

}  // namespace flexi::server
