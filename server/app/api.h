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
//   POST   /v1/sessions/{id}/edits              body: one edit (protocol/edit.h), or undo / redo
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
// WebSocket: /v1/sessions/{id}/ws, subprotocol flexistickers.v1 (server/app/session_socket.h,
// protocol/README.md; the binary frame header in protocol/wire.h). POST /v1/texture is
// server/app/texture_route.h, /metrics server/app/server_metrics.h.

#include <chrono>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "server/app/http_util.h"
#include "server/app/server_metrics.h"
#include "server/app/session_manager.h"
#include "server/app/session_socket.h"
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

/// The router: the table of routes above (api.cpp's routes(), one short handler each). A path that
/// matches no route is a static file (when a web root is set) or 404; a path that matches with
/// another method is 405 with `Allow`. HEAD is answered wherever GET is. /v1 needs the bearer
/// token when one is set; /healthz, /readyz and /metrics never do. Thread-safe: the transport calls
/// handle() on any worker.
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

 private:
  struct Call;  // one request as a handler sees it: the request, the path's {parameters}, the session
  using Handler = Response (Api::*)(Call&);
  enum class Needs {
    kNothing,  // no token, no session (the operational routes)
    kToken,    // the bearer token when one is set
    kSession,  // the token, and {id} a session that is built (409 while building, 404 unknown)
  };
  struct Route {
    http::verb verb;
    std::string_view pattern;  // "/v1/sessions/{id}/stickers/{s}": literal or {parameter} segments
    Needs needs;
    Handler handler;
  };
  static const std::vector<Route>& routes();
  HttpResponse dispatch(const Request& req);
  Response editAnswer(Call& call, const nlohmann::json& edit, http::status created_status);

  Response healthz(Call& call);
  Response readyz(Call& call);
  Response metrics(Call& call);
  Response openapi(Call& call);
  Response texture(Call& call);
  Response demo(Call& call);
  Response createSession(Call& call);
  Response getSession(Call& call);
  Response deleteSession(Call& call);
  Response postImage(Call& call);
  Response getImage(Call& call);
  Response postEdit(Call& call);
  Response undo(Call& call);
  Response redo(Call& call);
  Response addSticker(Call& call);
  Response updateSticker(Call& call);
  Response removeSticker(Call& call);
  Response addConstraint(Call& call);
  Response moveConstraint(Call& call);
  Response deleteConstraint(Call& call);
  Response atlas(Call& call);
  Response modelGlb(Call& call);
  Response modelZip(Call& call);
  Response mapping(Call& call);

  SessionManager& sessions_;
  ApiOptions options_;
  std::optional<StaticFiles> static_files_;
  std::string openapi_;
  std::function<TransportMetricsSnapshot()> transport_;
  std::shared_ptr<WebSocketHandler> ws_;
  ServerMetrics metrics_;
  std::atomic<bool> draining_{false};
  std::mutex ready_mu_;  // the store's last write check (/readyz), at most one a second
  std::optional<std::chrono::steady_clock::time_point> ready_checked_;
  Status ready_status_;
};

}  // namespace flexi::server
