// WebSocket protocol flexistickers.v1 (protocol/README.md):
//   server → client, on join: {"op": "hello", "session": ..., "revision": r, "state": ...,
//     "mesh": {...}, "atlas": {...}, "renderer": ...}; then a binary mesh frame (GLB with Draco:
//     positions, normals, atlas UVs); then atlas frames as they are painted.
//   client → server: any edit of session_state.h, {"op": "undo"}, {"op": "redo"},
//     {"op": "get_mapping", "sticker": s}, {"op": "ping"}; each may carry "seq" (a number the
//     reply repeats).
//   server → client replies: {"op": "ack", "seq", "revision", "created"?} to the sender;
//     {"op": "state", "revision", "state", "by"} to every client of the session (collaborators
//     see each other's edits); {"op": "mapping", ...}; {"op": "pong"}; {"op": "error", "seq",
//     "status", "message"} (an HTTP-like status: 400 malformed, 404 unknown, 409 conflict,
//     413/422 rejected) — the connection and the session stay usable.
//   Binary frames from the server start with Api::frameHeader.
#include "server/app/api.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "core/common/json_parse.h"
#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "protocol/constraints_json.h"
#include "server/app/multipart.h"

namespace flexi::server {
namespace {

using nlohmann::json;

http::status httpStatus(StatusCode code) {
  switch (code) {
    case StatusCode::kOk:
      return http::status::ok;
    case StatusCode::kParseError:
      return http::status::bad_request;
    case StatusCode::kInvalidArgument:
      return http::status::unprocessable_entity;
    case StatusCode::kNotFound:
      return http::status::not_found;
    case StatusCode::kFailedPrecondition:
      return http::status::conflict;
    case StatusCode::kResourceExhausted:
      return http::status::payload_too_large;
    case StatusCode::kUnimplemented:
      return http::status::not_implemented;
    case StatusCode::kIoError:
      return http::status::internal_server_error;
  }
  return http::status::internal_server_error;
}

Response jsonResponse(const Request& req, http::status status, const json& body) {
  return makeTextResponse(req, status, body.dump(), "application/json");
}

Response binaryResponse(const Request& req, std::string body, std::string_view type) {
  Response r = makeTextResponse(req, http::status::ok, std::move(body), type);
  return r;
}

std::string_view sv(boost::beast::string_view s) { return {s.data(), s.size()}; }

// The media type of a stored image from its first bytes (assets are stored without one).
std::string imageMediaType(std::string_view bytes) {
  const std::string format = imageFormatFromMagic(bytes);
  if (format == "png" || format == "jpeg" || format == "gif" || format == "webp" || format == "tiff" || format == "bmp")
    return "image/" + format;
  return "application/octet-stream";
}

std::vector<std::string> splitPath(std::string_view target) {
  const size_t q = target.find('?');
  std::string_view path = target.substr(0, q);
  std::vector<std::string> parts;
  size_t start = 1;
  while (start <= path.size()) {
    const size_t end = path.find('/', start);
    const std::string_view part =
        path.substr(start, end == std::string_view::npos ? std::string_view::npos : end - start);
    if (!part.empty()) parts.emplace_back(part);
    if (end == std::string_view::npos) break;
    start = end + 1;
  }
  return parts;
}

bool iequals(std::string_view a, std::string_view b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

// Compares in time independent of where the strings differ (the token is a secret; its length is
// not).
bool constantTimeEquals(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

// `Authorization: Bearer TOKEN`: the scheme is case-insensitive (RFC 9110 §11.1), one or more
// spaces before the token.
bool bearerTokenMatches(std::string_view header, std::string_view token) {
  const size_t space = header.find(' ');
  if (space == std::string_view::npos || !iequals(header.substr(0, space), "bearer")) return false;
  std::string_view credentials = header.substr(space);
  while (!credentials.empty() && credentials.front() == ' ') credentials.remove_prefix(1);
  return constantTimeEquals(credentials, token);
}

std::string queryParam(std::string_view target, const std::string& name) {
  const size_t q = target.find('?');
  if (q == std::string_view::npos) return {};
  std::string_view query = target.substr(q + 1);
  while (!query.empty()) {
    const size_t amp = query.find('&');
    const std::string_view kv = query.substr(0, amp);
    const size_t eq = kv.find('=');
    if (kv.substr(0, eq) == name) return std::string(eq == std::string_view::npos ? "" : kv.substr(eq + 1));
    if (amp == std::string_view::npos) break;
    query = query.substr(amp + 1);
  }
  return {};
}

// Depth-limited and without duplicate keys (core/common/json_parse.h): a hostile body can neither
// recurse the server to death nor say two things at once.
Expected<json> parseBody(const Request& req) {
  auto body = parseJson(req.body());
  if (!body) {
    const std::string& why = body.status().message();  // "not valid JSON at byte ...", or depth / duplicate key
    return parseError(why.starts_with("not valid JSON") ? "the request body is " + why : "the request body is refused: " + why);
  }
  if (!body->is_object()) return parseError("the request body must be a JSON object");
  return body;
}

}  // namespace

Response problemResponse(const Request& req, http::status code, const std::string& detail) {
  const json body = {{"type", "about:blank"},
                     {"title", std::string(http::obsolete_reason(code))},
                     {"status", static_cast<int>(code)},
                     {"detail", detail}};
  return makeTextResponse(req, code, body.dump(), "application/problem+json");
}

Response problemResponse(const Request& req, const Status& status) {
  return problemResponse(req, httpStatus(status.code()), status.message());
}

std::string Api::frameHeader(uint8_t opcode, uint8_t format, uint8_t flags, uint64_t revision, int width, int height) {
  std::string h(16, '\0');
  h[0] = static_cast<char>(opcode);
  h[1] = static_cast<char>(format);
  h[2] = static_cast<char>(flags);
  for (int k = 0; k < 8; ++k) h[4 + k] = static_cast<char>((revision >> (8 * k)) & 0xff);
  h[12] = static_cast<char>(width & 0xff);
  h[13] = static_cast<char>((width >> 8) & 0xff);
  h[14] = static_cast<char>(height & 0xff);
  h[15] = static_cast<char>((height >> 8) & 0xff);
  return h;
}

// ---------------------------------------------------------------------------------------------
// WebSocket

namespace {

// One painted frame to one client: the binary atlas frame, then its "frame" summary.
void sendFrame(Connection& c, const FrameEvent& e) {
  std::string msg = Api::frameHeader(1, e.jpeg ? 2 : 1, e.preview ? 1 : 0, e.revision, e.width, e.height);
  msg.append(e.encoded);
  c.send(std::move(msg), true);
  json problems = json::array(), mappings = json::array();
  for (const StickerStatus& st : e.stickers) {
    if (!st.painted) problems.push_back({{"sticker", st.id}, {"problem", st.problem}});
    if (st.mode_used.empty()) continue;
    json residuals = json::object();  // a mis-clicked pair stands out (protocol/README.md)
    for (const auto& [id, px] : st.residuals) residuals[id] = std::isfinite(px) ? json(px) : json(nullptr);
    mappings.push_back({{"sticker", st.id}, {"mode", st.mode_used}, {"residuals", std::move(residuals)}});
  }
  c.send(json{{"op", "frame"},
              {"revision", e.revision},
              {"preview", e.preview},
              {"painted_texels", e.painted_texels},
              {"seconds", e.seconds},
              {"unpainted", problems},
              {"mappings", mappings}}
             .dump());
}

// A joining connection's subscription before and after its hello (SessionSocket::onOpen).
struct JoinGate {
  std::mutex mu;
  bool open = false;       // the hello and the mesh frame are queued
  uint64_t revision = 0;   // the hello's
  std::vector<json> held;  // events that arrived before
};

class SessionSocket final : public WebSocketHandler {
 public:
  SessionSocket(SessionManager& sessions, const ApiOptions& options) : sessions_(sessions), options_(options) {}

  UpgradeDecision onUpgrade(const Request& upgrade) override {
    const std::vector<std::string> p = splitPath(sv(upgrade.target()));
    if (p.size() != 4 || p[0] != "v1" || p[1] != "sessions" || p[3] != "ws")
      return UpgradeDecision::reject(http::status::not_found, "no WebSocket here: use /v1/sessions/{id}/ws");
    if (!options_.bearer_token.empty()) {
      // Browsers cannot set Authorization on a WebSocket: the token may also come as the
      // access_token query parameter (RFC 6750 §2.3).
      const bool header = bearerTokenMatches(sv(upgrade[http::field::authorization]), options_.bearer_token);
      if (!header && !constantTimeEquals(queryParam(sv(upgrade.target()), "access_token"), options_.bearer_token))
        return UpgradeDecision::reject(http::status::unauthorized, "this server needs a bearer token");
    }
    if (auto build = sessions_.buildStatus(p[2]); build && !build->done)
      return negotiateSubprotocol(upgrade, "flexistickers.v1", false);  // progress until it is ready
    auto s = sessions_.get(p[2]);
    if (!s) return UpgradeDecision::reject(http::status::not_found, s.status().message());
    return negotiateSubprotocol(upgrade, "flexistickers.v1", false);
  }

  void onRateLimited(const std::shared_ptr<Connection>& conn) override {
    conn->send(json{{"op", "error"}, {"status", 429}, {"message", "too many messages: this one was dropped"}}.dump());
  }

  void onOpen(const std::shared_ptr<Connection>& conn) override {
    const std::vector<std::string> p = splitPath(sv(conn->upgradeRequest().target()));
    const std::string id = p.size() > 2 ? p[2] : "";
    // A session still being built (POST /v1/sessions?async=1): the build publishes its progress,
    // which goes out as progress messages; the join continues when it is done (on the builder's
    // thread). No worker waits meanwhile.
    std::weak_ptr<Connection> weak = conn;
    struct Watch {
      std::mutex mu;  // the first call (this worker) and the builder's may overlap
      double last = -1;
      bool finished = false;
    };
    auto watch = std::make_shared<Watch>();
    const auto token = sessions_.watchBuild(id, [this, weak, id, watch](const SessionManager::BuildStatus& build) {
      std::lock_guard<std::mutex> lock(watch->mu);
      if (watch->finished) return;  // a stale first call after the end
      auto c = weak.lock();
      if (!c || !c->isOpen()) return;
      if (build.done) watch->finished = true;
      double* last = &watch->last;
      if (build.done && !build.error.isOk()) {
        c->send(json{{"op", "error"},
                     {"status", static_cast<int>(httpStatus(build.error.code()))},
                     {"message", "building the session failed: " + build.error.message()}}
                    .dump());
        c->close(1011, "the session could not be built");
        return;
      }
      if (build.fraction != *last || build.done)
        c->send(json{{"op", "progress"}, {"stage", build.stage}, {"fraction", build.fraction}}.dump());
      *last = build.fraction;
      if (build.done) join(c, id);
    });
    if (token) {
      std::lock_guard<std::mutex> lock(mu_);
      watching_[conn->id()] = {id, *token};
      return;
    }
    join(conn, id);
  }

  // The opening of a session's WebSocket: subscription, hello, mesh frame, current frame.
  void join(const std::shared_ptr<Connection>& conn, const std::string& id) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      watching_.erase(conn->id());
    }
    auto s = sessions_.get(id);
    if (!s) {
      conn->close(1008, "no such session");
      return;
    }
    std::shared_ptr<LiveSession> session = *s;
    std::weak_ptr<Connection> weak = conn;
    // Nothing reaches the client before its hello and mesh frame, and no frame older than the
    // hello's revision after them (a paint in flight when it joined): events are held until the
    // hello is out, frames dropped (requestFrame below paints the current revision).
    auto gate = std::make_shared<JoinGate>();
    Subscriber sub;
    sub.on_frame = [weak, gate](const FrameEvent& e) {
      auto c = weak.lock();
      if (!c) return;
      std::lock_guard<std::mutex> lock(gate->mu);
      if (!gate->open || e.revision < gate->revision) return;
      sendFrame(*c, e);
    };
    sub.on_removed = [weak](const std::string& reason) {
      auto c = weak.lock();
      if (!c) return;
      c->send(json{{"op", "error"}, {"status", 404}, {"message", reason}}.dump());
      c->close(kSessionDeletedCloseCode, reason);
    };
    sub.on_event = [weak, gate](const json& event) {
      auto c = weak.lock();
      if (!c) return;
      std::lock_guard<std::mutex> lock(gate->mu);
      if (!gate->open) {
        gate->held.push_back(event);
        return;
      }
      c->send(event.dump());
    };
    const uint64_t token = session->subscribe(std::move(sub));
    {
      std::lock_guard<std::mutex> lock(mu_);
      joined_[conn->id()] = {session, token};
    }
    auto glb = session->meshGlb();
    json hello = session->describe();
    // Read before the gate's lock: the painter takes the session's subscriber lock, then gate locks.
    const std::shared_ptr<const FrameEvent> latest = session->latestFrame();
    hello["op"] = "hello";
    hello["session"] = session->id();
    {
      std::lock_guard<std::mutex> lock(gate->mu);
      gate->open = true;
      gate->revision = hello["revision"].get<uint64_t>();
      conn->send(hello.dump());
      if (glb) {
        std::string msg = Api::frameHeader(2, 3, 0, gate->revision, 0, 0);
        msg.append(reinterpret_cast<const char*>(glb->data()), glb->size());
        conn->send(std::move(msg), true);
      }
      for (const json& event : gate->held)  // what happened after the hello's state
        if (!event.contains("revision") || event["revision"].get<uint64_t>() > gate->revision) conn->send(event.dump());
      gate->held.clear();
      // The current full frame, when there is one, to this client alone; else a paint for all.
      if (latest && latest->revision == gate->revision && !latest->preview) {
        sendFrame(*conn, *latest);
        return;
      }
    }
    session->requestFrame();
  }

  void onMessage(const std::shared_ptr<Connection>& conn, std::string payload, bool binary) override {
    std::shared_ptr<LiveSession> session;
    {
      std::lock_guard<std::mutex> lock(mu_);
      auto it = joined_.find(conn->id());
      if (it != joined_.end()) session = it->second.session;
    }
    auto error = [&](int status, const std::string& message, const json& seq) {
      json e = {{"op", "error"}, {"status", status}, {"message", message}};
      if (!seq.is_null()) e["seq"] = seq;
      conn->send(e.dump());
    };
    if (!session) return error(410, "this connection has no session", nullptr);
    if (binary) return error(400, "binary messages are not accepted from clients", nullptr);
    auto parsed = parseJson(payload);
    if (!parsed) {
      const std::string& why = parsed.status().message();
      return error(400, why.starts_with("not valid JSON") ? "not a JSON object: " + why : why, nullptr);
    }
    json msg = std::move(*parsed);
    if (!msg.is_object()) return error(400, "not a JSON object", nullptr);
    json seq = nullptr;
    if (auto it = msg.find("seq"); it != msg.end()) {
      seq = *it;
      msg.erase("seq");
      if (!seq.is_number_integer()) return error(400, "seq: expected an integer", nullptr);
    }
    if (!msg.contains("op") || !msg["op"].is_string()) return error(400, "op: required string field missing", seq);
    const std::string op = msg["op"].get<std::string>();
    if (op == "ping") {
      json pong = {{"op", "pong"}, {"revision", session->revision()}};
      if (!seq.is_null()) pong["seq"] = seq;
      return conn->send(pong.dump());
    }
    if (op == "get_mapping") {
      if (!msg.contains("sticker") || !msg["sticker"].is_string())
        return error(400, "sticker: expected a sticker id", seq);
      auto m = session->mappingJson(msg["sticker"].get<std::string>());
      if (!m) return error(static_cast<int>(httpStatus(m.status().code())), m.status().message(), seq);
      json out = std::move(*m);
      out["op"] = "mapping";
      if (!seq.is_null()) out["seq"] = seq;
      return conn->send(out.dump());
    }
    auto reply = [&](const LiveSession::EditAck& a) {
      json r = {{"op", "ack"}, {"revision", a.revision}};
      if (!a.created.empty()) r["created"] = a.created;
      if (a.repeated) r["repeated"] = true;
      if (!seq.is_null()) r["seq"] = seq;
      conn->send(r.dump());
    };
    // The ack goes out inside the edit, before the state broadcast it makes (a repeat makes none).
    auto ack = session->edit(msg, conn->id(), reply);
    if (!ack) return error(static_cast<int>(httpStatus(ack.status().code())), ack.status().message(), seq);
    if (ack->repeated) reply(*ack);
  }

  void onClose(const std::shared_ptr<Connection>& conn, const CloseInfo&) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (auto w = watching_.find(conn->id()); w != watching_.end()) {
      sessions_.unwatchBuild(w->second.first, w->second.second);
      watching_.erase(w);
    }
    auto it = joined_.find(conn->id());
    if (it == joined_.end()) return;
    it->second.session->unsubscribe(it->second.token);
    joined_.erase(it);
  }

 private:
  struct Joined {
    std::shared_ptr<LiveSession> session;
    uint64_t token = 0;
  };
  SessionManager& sessions_;
  ApiOptions options_;
  std::mutex mu_;
  std::map<uint64_t, Joined> joined_;
  std::map<uint64_t, std::pair<std::string, uint64_t>> watching_;  // connection → the build it waits for
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// HTTP

Api::Api(SessionManager& sessions, ApiOptions options) : sessions_(sessions), options_(std::move(options)) {
  if (!options_.web_root.empty()) {
    auto files = StaticFiles::open(options_.web_root);
    if (files) static_files_.emplace(std::move(*files));
  }
  if (!options_.openapi_path.empty()) {
    std::ifstream in(options_.openapi_path, std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    openapi_ = text.str();
  }
  ws_ = std::make_shared<SessionSocket>(sessions_, options_);
}

std::shared_ptr<WebSocketHandler> Api::webSocketHandler() { return ws_; }

HttpResponse Api::handle(Request req) {
  requests_.fetch_add(1);
  const std::vector<std::string> p = splitPath(sv(req.target()));
  const bool api = !p.empty() && p[0] == "v1";
  if (!api && p != std::vector<std::string>{"healthz"} && p != std::vector<std::string>{"readyz"} &&
      p != std::vector<std::string>{"metrics"}) {
    if (static_files_) return static_files_->serve(req);
    return problemResponse(req, http::status::not_found, "no such resource: " + std::string(sv(req.target())));
  }
  if (api && !options_.bearer_token.empty()) {
    if (!bearerTokenMatches(sv(req[http::field::authorization]), options_.bearer_token)) {
      Response r = problemResponse(req, http::status::unauthorized, "this server needs a bearer token");
      r.set(http::field::www_authenticate, "Bearer");
      return r;
    }
  }
  Response r = route(req);
  if (r.result_int() >= 400) errors_.fetch_add(1);
  return r;
}

Response Api::route(const Request& req) {
  const std::vector<std::string> p = splitPath(sv(req.target()));
  const auto method = req.method();
  auto bad_method = [&] { return problemResponse(req, http::status::method_not_allowed, "method not allowed here"); };
  const bool read_only = method == http::verb::get || method == http::verb::head;
  // The operational routes and the OpenAPI document are read-only.
  if ((p.size() == 1 && (p[0] == "healthz" || p[0] == "readyz" || p[0] == "metrics")) ||
      (p.size() == 2 && p[1] == "openapi.json")) {
    if (!read_only) {
      Response r = problemResponse(req, http::status::method_not_allowed, "only GET and HEAD are allowed here");
      r.set(http::field::allow, "GET, HEAD");
      return r;
    }
  }
  if (p.size() == 1 && p[0] == "healthz") return makeTextResponse(req, http::status::ok, "ok\n");
  if (p.size() == 1 && p[0] == "readyz") {
    if (draining_) {
      Response r = problemResponse(req, http::status::service_unavailable, "draining: this server is stopping");
      r.set(http::field::retry_after, "1");
      return r;
    }
    auto list = sessions_.store().listSessions();
    if (!list) return problemResponse(req, http::status::service_unavailable, "store: " + list.status().message());
    return makeTextResponse(req, http::status::ok, "ready\n");
  }
  if (p.size() == 1 && p[0] == "metrics") return metrics(req);
  if (p.size() == 2 && p[1] == "openapi.json") {
    if (openapi_.empty()) return problemResponse(req, http::status::not_found, "no OpenAPI document configured");
    return makeTextResponse(req, http::status::ok, openapi_, "application/json");
  }
  if (p.size() == 2 && p[1] == "texture") {
    if (method != http::verb::post) return bad_method();
    return textureOneShot(req);
  }
  if (p.size() == 2 && p[1] == "demo") {
    // Where the web client goes when opened without ?session=.
    if (method != http::verb::get) return bad_method();
    if (options_.demo_session.empty())
      return problemResponse(req, http::status::not_found, "this server has no demo session (started with --no-demo)");
    return jsonResponse(req, http::status::ok, {{"session", options_.demo_session}});
  }
  if (p.size() < 2 || p[1] != "sessions")
    return problemResponse(req, http::status::not_found, "no such resource: " + std::string(sv(req.target())));
  if (p.size() == 2) {
    if (method != http::verb::post) return bad_method();
    if (sessions_.atSessionLimit()) {
      Response r = problemResponse(
          req, http::status::service_unavailable,
          "this server holds its maximum of " + std::to_string(sessions_.options().max_sessions) + " sessions");
      r.set(http::field::retry_after, "3600");
      return r;
    }
    std::string format = queryParam(sv(req.target()), "format");
    if (format.empty()) format = std::string(sv(req["X-Filename"]));
    if (queryParam(sv(req.target()), "async") == "1") {
      // 202 at once; the setup's progress is at GET /v1/sessions/{id} and on the session's WebSocket.
      auto id = sessions_.createAsync(req.body(), format);
      if (!id) return problemResponse(req, id.status());
      Response r = jsonResponse(req, http::status::accepted, {{"id", *id}, {"status", "building"}});
      r.set(http::field::location, "/v1/sessions/" + *id);
      return r;
    }
    auto s = sessions_.create(req.body(), format);
    if (!s) return problemResponse(req, s.status());
    return jsonResponse(req, http::status::created, (*s)->describe());
  }
  if (p.size() == 3 && method == http::verb::delete_) {
    // An asset pipeline's cleanup: journal, snapshots and the assets no other session uses go;
    // connected clients are closed with the reason.
    if (p[2] == options_.demo_session)
      return problemResponse(req, http::status::forbidden, "the demo session cannot be deleted");
    if (Status st = sessions_.remove(p[2], "the session was deleted"); !st) return problemResponse(req, st);
    return makeTextResponse(req, http::status::no_content, "");
  }
  if (auto build = sessions_.buildStatus(p[2]); build) {
    if (!build->done) {
      if (p.size() != 3 || method != http::verb::get)
        return problemResponse(req, http::status::conflict, "the session is still being built (GET it for progress)");
      return jsonResponse(
          req, http::status::accepted,
          {{"id", p[2]}, {"status", "building"}, {"stage", build->stage}, {"fraction", build->fraction}});
    }
    if (!build->error.isOk())
      return problemResponse(req,
                             Status(build->error.code(), "building the session failed: " + build->error.message()));
  }
  auto found = sessions_.get(p[2]);
  if (!found) return problemResponse(req, found.status());
  LiveSession& session = **found;
  auto editResponse = [&](const json& edit, http::status ok_status) {
    auto ack = session.edit(edit, "rest");  // broadcasts its state to the WebSocket clients
    if (!ack) return problemResponse(req, ack.status());
    edits_.fetch_add(1);
    json body = {{"revision", ack->revision}};
    if (!ack->created.empty()) body["created"] = ack->created;
    if (ack->repeated) {
      body["repeated"] = true;
      return jsonResponse(req, http::status::ok, body);  // nothing changed, nothing created now
    }
    return jsonResponse(req, ok_status, body);
  };
  if (p.size() == 3) {
    if (method != http::verb::get) return bad_method();
    return jsonResponse(req, http::status::ok, session.describe());
  }
  const std::string& what = p[3];
  if (p.size() == 4 && what == "images") {
    if (method != http::verb::post) return bad_method();
    auto image = sessions_.putImage(req.body(), "image", session.id());
    if (!image) return problemResponse(req, image.status());
    return jsonResponse(req, http::status::created,
                        {{"image", image->id}, {"width", image->width}, {"height", image->height}});
  }
  if (p.size() == 5 && what == "images") {
    // A sticker's photo or mask, for clients that show it. Only assets this session's stickers
    // use: asset ids are content hashes, and other sessions' photos are not this client's business.
    if (method != http::verb::get && method != http::verb::head) return bad_method();
    const SessionState state = session.state();
    const bool used = std::any_of(state.stickers.begin(), state.stickers.end(),
                                  [&](const StickerSpec& s) { return s.image == p[4] || s.mask == p[4]; });
    if (!used)
      return problemResponse(req, http::status::not_found, "no sticker of this session uses the image " + p[4]);
    auto asset = sessions_.store().getAsset(p[4]);
    if (!asset) return problemResponse(req, asset.status());
    const std::string type = imageMediaType(asset->bytes);  // before the bytes are moved out
    Response r = binaryResponse(req, std::move(asset->bytes), type);
    r.set(http::field::cache_control, "private, max-age=31536000, immutable");  // content-addressed
    return r;
  }
  if (p.size() == 4 && (what == "edits" || what == "undo" || what == "redo")) {
    if (method != http::verb::post) return bad_method();
    if (what != "edits") return editResponse({{"op", what}}, http::status::ok);
    auto body = parseBody(req);
    if (!body) return problemResponse(req, body.status());
    return editResponse(*body, http::status::ok);
  }
  if (what == "stickers" && p.size() >= 4 && p.size() <= 7) {
    auto body = req.body().empty() ? Expected<json>(json::object()) : parseBody(req);
    if (!body) return problemResponse(req, body.status());
    json edit = *body;
    if (p.size() == 4) {
      if (method != http::verb::post) return bad_method();
      edit["op"] = "add_sticker";
      return editResponse(edit, http::status::created);
    }
    edit["sticker"] = p[4];
    if (p.size() == 5) {
      if (method == http::verb::patch) {
        edit["op"] = "update_sticker";
        return editResponse(edit, http::status::ok);
      }
      if (method == http::verb::delete_)
        return editResponse({{"op", "remove_sticker"}, {"sticker", p[4]}}, http::status::ok);
      return bad_method();
    }
    if (p[5] == "constraints") {
      if (p.size() == 6) {
        if (method != http::verb::post) return bad_method();
        edit["op"] = "add_constraint";
        return editResponse(edit, http::status::created);
      }
      edit["constraint"] = p[6];
      if (method == http::verb::patch) {
        edit["op"] = "move_constraint";
        return editResponse(edit, http::status::ok);
      }
      if (method == http::verb::delete_)
        return editResponse({{"op", "delete_constraint"}, {"sticker", p[4]}, {"constraint", p[6]}}, http::status::ok);
      return bad_method();
    }
  }
  if (p.size() == 4 && what == "atlas") {
    if (method != http::verb::get && method != http::verb::head) return bad_method();
    auto frame = session.renderNow();
    if (!frame) return problemResponse(req, frame.status());
    const std::string format = queryParam(sv(req.target()), "format");
    if (!format.empty() && format != "png" && format != "jpeg")
      return problemResponse(req, http::status::bad_request, "format: expected png or jpeg");
    Image8 atlas = std::move(frame->atlas);
    if (const std::string size = queryParam(sv(req.target()), "size"); !size.empty()) {
      const int n = std::atoi(size.c_str());
      if (n < 1 || n > atlas.width || size.find_first_not_of("0123456789") != std::string::npos)
        return problemResponse(req, http::status::bad_request, "size: expected 1.." + std::to_string(atlas.width));
      atlas = toImage8(resizeLinear(toLinear(atlas), n, std::max(1, int(int64_t(atlas.height) * n / atlas.width))));
    }
    ImageWriteOptions wo;
    wo.format = format == "jpeg" ? ImageFileFormat::kJpeg : ImageFileFormat::kPng;
    auto bytes = encodeImage(atlas, wo);
    if (!bytes) return problemResponse(req, bytes.status());
    Response r =
        binaryResponse(req, std::string(bytes->begin(), bytes->end()), format == "jpeg" ? "image/jpeg" : "image/png");
    r.set("X-Revision", std::to_string(session.revision()));
    return r;
  }
  if (p.size() == 4 && what == "model.glb") {
    if (method != http::verb::get) return bad_method();
    auto glb = session.exportGlb(queryParam(sv(req.target()), "draco") == "1");
    if (!glb) return problemResponse(req, glb.status());
    return binaryResponse(req, std::string(glb->begin(), glb->end()), "model/gltf-binary");
  }
  if (p.size() == 4 && what == "model.zip") {
    if (method != http::verb::get) return bad_method();
    auto zip = session.exportObjZip();
    if (!zip) return problemResponse(req, zip.status());
    Response r = binaryResponse(req, std::move(*zip), "application/zip");
    r.set(http::field::content_disposition, "attachment; filename=\"model.zip\"");
    return r;
  }
  if (p.size() == 4 && what == "mapping") {
    if (method != http::verb::get) return bad_method();
    auto m = session.mappingJson(queryParam(sv(req.target()), "sticker"));
    if (!m) return problemResponse(req, m.status());
    return jsonResponse(req, http::status::ok, *m);
  }
  return problemResponse(req, http::status::not_found, "no such resource: " + std::string(sv(req.target())));
}

Response Api::textureOneShot(const Request& req) {
  auto boundary = multipartBoundary(sv(req[http::field::content_type]));
  if (!boundary)
    return problemResponse(req,
                           boundary.status().code() == StatusCode::kParseError ? http::status::bad_request
                                                                                : http::status::unsupported_media_type,
                           boundary.status().message());
  auto parts = parseMultipart(req.body(), *boundary);
  if (!parts) return problemResponse(req, parts.status());
  const FormPart* mesh_part = nullptr;
  std::vector<const FormPart*> images, constraint_parts;
  std::string atlas_size, mode, draco;
  for (const FormPart& part : *parts) {
    if (part.name == "mesh") {
      if (mesh_part) return problemResponse(req, http::status::bad_request, "more than one \"mesh\" part");
      mesh_part = &part;
    } else if (part.name == "image") {
      images.push_back(&part);
    } else if (part.name == "constraints") {
      constraint_parts.push_back(&part);
    } else if (part.name == "atlas_size") {
      atlas_size = std::string(part.body);
    } else if (part.name == "mode") {
      mode = std::string(part.body);
    } else if (part.name == "draco") {
      draco = std::string(part.body);
    } else {
      return problemResponse(req, http::status::bad_request, "unknown form field \"" + part.name + "\"");
    }
  }
  if (!mesh_part) return problemResponse(req, http::status::bad_request, "the form has no \"mesh\" file");
  if (images.empty()) return problemResponse(req, http::status::bad_request, "the form has no \"image\" file");
  if (images.size() != constraint_parts.size())
    return problemResponse(req, http::status::bad_request,
                           std::to_string(images.size()) + " images but " + std::to_string(constraint_parts.size()) +
                               " constraint sets: each image needs its \"constraints\"");
  const ManagerOptions& mo = sessions_.options();
  if (static_cast<int>(images.size()) > mo.limits.max_stickers)
    return problemResponse(req, http::status::payload_too_large,
                           "at most " + std::to_string(mo.limits.max_stickers) + " images per request");
  TexturingOptions to = mo.texturing;
  if (!atlas_size.empty()) {
    if (atlas_size.find_first_not_of("0123456789") != std::string::npos || atlas_size.size() > 5)
      return problemResponse(req, http::status::bad_request, "atlas_size: expected an integer");
    to.atlas_size = std::stoi(atlas_size);
  }
  std::optional<MappingMode> mode_override;
  if (!mode.empty()) {
    auto m = parseMappingMode(mode);
    if (!m) return problemResponse(req, http::status::bad_request, "mode: " + m.status().message());
    mode_override = *m;
  }
  auto mesh = readMeshFromMemory(mesh_part->body, mesh_part->filename, sessions_.meshReadOptions());
  if (!mesh) return problemResponse(req, mesh.status());
  if (mesh->numFaces() > mo.max_mesh_faces)
    return problemResponse(
        req, http::status::payload_too_large,
        "the mesh has " + std::to_string(mesh->numFaces()) + " faces; at most " + std::to_string(mo.max_mesh_faces));
  std::map<std::string, std::string> assets;
  for (size_t k = 0; k < images.size(); ++k) assets["image" + std::to_string(k)] = std::string(images[k]->body);
  const MeshSize size{mesh->numVertices(), mesh->numFaces()};
  SessionState state;
  for (size_t k = 0; k < images.size(); ++k) {
    const std::string where = "constraints " + std::to_string(k + 1) + ": ";
    auto set = protocol::parseConstraintSet(constraint_parts[k]->body);
    if (!set) return problemResponse(req, Status(set.status().code(), where + set.status().message()));
    const MappingMode m = mode_override.value_or(set->mode.value_or(kDefaultMappingMode));
    auto added = applyEdit(
        state, {{"op", "add_sticker"}, {"image", "image" + std::to_string(k)}, {"mode", toString(m)}}, size, mo.limits);
    if (!added) return problemResponse(req, added.status());
    state = std::move(added->state);
    for (const Constraint& c : set->constraints) {
      json edit = protocol::toJson(c);
      edit["op"] = "add_constraint";
      edit["sticker"] = added->created;
      auto r = applyEdit(state, edit, size, mo.limits);
      if (!r) return problemResponse(req, Status(r.status().code(), where + r.status().message()));
      state = std::move(r->state);
    }
  }
  auto loader = [&assets](const std::string& id) -> Expected<std::string> {
    auto it = assets.find(id);
    if (it == assets.end()) return notFound("no image " + id);
    return it->second;
  };
  auto session = TexturingSession::create(std::move(mesh).value(), to, loader);
  if (!session) return problemResponse(req, session.status());
  auto frame = (*session)->render(state);
  if (!frame) return problemResponse(req, frame.status());
  for (size_t k = 0; k < frame->stickers.size(); ++k)
    if (!frame->stickers[k].painted)
      return problemResponse(req, http::status::unprocessable_entity,
                             "image " + std::to_string(k + 1) + ": " + frame->stickers[k].problem);
  auto glb = (*session)->exportGlb(state, draco == "1" || draco == "true");
  if (!glb) return problemResponse(req, glb.status());
  Response r = binaryResponse(req, std::string(glb->begin(), glb->end()), "model/gltf-binary");
  r.set("X-Painted-Texels", std::to_string(frame->painted_texels));
  return r;
}

Response Api::metrics(const Request& req) {
  std::ostringstream out;
  auto counter = [&](const char* name, const char* help, uint64_t v) {
    out << "# HELP " << name << ' ' << help << "\n# TYPE " << name << " counter\n" << name << ' ' << v << '\n';
  };
  auto gauge = [&](const char* name, const char* help, double v) {
    out << "# HELP " << name << ' ' << help << "\n# TYPE " << name << " gauge\n" << name << ' ' << v << '\n';
  };
  counter("flexi_http_requests_total", "HTTP requests handled by the application", requests_.load());
  counter("flexi_http_errors_total", "HTTP answers with status >= 400", errors_.load());
  counter("flexi_edits_total", "edits applied through REST", edits_.load());
  counter("flexi_frames_total", "atlas frames painted for WebSocket clients", sessions_.framesRendered());
  gauge("flexi_live_sessions", "sessions in memory", double(sessions_.liveSessions()));
  // Paint latency histogram (seconds) over the frames since the last scrape, cumulative buckets.
  std::mutex& hist_mu = hist_mu_;
  std::vector<uint64_t>& buckets = hist_buckets_;
  uint64_t& count = hist_count_;
  double& sum = hist_sum_;
  const double bounds[8] = {0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0};
  {
    std::lock_guard<std::mutex> lock(hist_mu);
    for (double s : sessions_.takeRenderSeconds()) {
      for (int k = 0; k < 8; ++k)
        if (s <= bounds[k]) ++buckets[k];
      ++count;
      sum += s;
    }
    out << "# HELP flexi_paint_seconds time to sync the engine and paint one frame\n"
        << "# TYPE flexi_paint_seconds histogram\n";
    for (int k = 0; k < 8; ++k) out << "flexi_paint_seconds_bucket{le=\"" << bounds[k] << "\"} " << buckets[k] << '\n';
    out << "flexi_paint_seconds_bucket{le=\"+Inf\"} " << count << '\n'
        << "flexi_paint_seconds_sum " << sum << '\n'
        << "flexi_paint_seconds_count " << count << '\n';
  }
  if (transport_) {
    const TransportMetricsSnapshot t = transport_();
    gauge("flexi_open_connections", "TCP connections open", double(t.open_connections));
    gauge("flexi_open_websockets", "WebSockets open", double(t.open_websockets));
    counter("flexi_transport_requests_total", "HTTP requests read", t.total_requests);
    counter("flexi_ws_messages_in_total", "WebSocket messages received", t.ws_messages_in);
    counter("flexi_ws_messages_out_total", "WebSocket messages sent", t.ws_messages_out);
    counter("flexi_slow_client_closes_total", "WebSockets closed for not reading", t.slow_client_closes);
    counter("flexi_rate_limited_messages_total", "WebSocket messages over the rate limit", t.rate_limited_messages);
    gauge("flexi_ws_queue_depth_max", "deepest outbound WebSocket queue seen", double(t.ws_queue_depth_max));
  }
  return makeTextResponse(req, http::status::ok, out.str(), "text/plain; version=0.0.4");
}

}  // namespace flexi::server
