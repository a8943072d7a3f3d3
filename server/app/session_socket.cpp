// WebSocket protocol flexistickers.v1 (protocol/README.md):
//   server → client, on join: {"op": "hello", "session": ..., "revision": r, "state": ...,
//     "mesh": {...}, "atlas": {...}, "renderer": ...}; then a binary mesh frame (GLB with Draco:
//     positions, normals, atlas UVs); then atlas frames as they are painted.
//   client → server: any edit (protocol/edit.h), {"op": "undo"}, {"op": "redo"},
//     {"op": "get_mapping", "sticker": s}, {"op": "ping"}; each may carry "seq" (a number the
//     reply repeats).
//   server → client replies: {"op": "ack", "seq", "revision", "created"?} to the sender;
//     {"op": "state", "revision", "state", "by"} to every client of the session (collaborators
//     see each other's edits); {"op": "mapping", ...}; {"op": "pong"}; {"op": "error", "seq",
//     "status", "message"} (an HTTP-like status: 400 malformed, 404 unknown, 409 conflict,
//     413/422 rejected) — the connection and the session stay usable.
//   Binary frames from the server start with the header of protocol/wire.h.
#include "server/app/session_socket.h"

#include <cmath>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "core/common/json_parse.h"
#include "protocol/edit_json.h"
#include "protocol/wire.h"
#include "server/app/http_util.h"

namespace flexi::server {

namespace {

using nlohmann::json;


// The Connection::sendLatest slot of frames: a client that reads slower than its session is
// painted gets the newest frame (atlas and summary) in place of a queued older one, never a backlog.
constexpr std::uint8_t kFrameSlot = 1;

// One painted frame to one client: the binary atlas frame, then its "frame" summary.
void sendFrame(Connection& c, const FrameEvent& e) {
  std::string msg = protocol::encodeFrameHeader({protocol::FrameOpcode::kAtlas,
                                                 e.jpeg ? protocol::FrameFormat::kJpeg : protocol::FrameFormat::kPng,
                                                 e.preview ? protocol::kFrameFlagPreview : std::uint8_t{0}, e.revision,
                                                 e.width, e.height});
  msg.append(e.encoded);
  std::vector<Connection::Message> frame;
  frame.emplace_back(std::move(msg), true);
  json problems = json::array(), mappings = json::array();
  for (const StickerStatus& st : e.stickers) {
    if (!st.painted) problems.push_back({{"sticker", st.id}, {"problem", st.problem}});
    if (st.mode_used.empty()) continue;
    json residuals = json::object();  // a mis-clicked pair stands out (protocol/README.md)
    for (const auto& [id, px] : st.residuals) residuals[id] = std::isfinite(px) ? json(px) : json(nullptr);
    mappings.push_back({{"sticker", st.id}, {"mode", st.mode_used}, {"residuals", std::move(residuals)}});
  }
  frame.emplace_back(json{{"op", "frame"},
                          {"revision", e.revision},
                          {"preview", e.preview},
                          {"painted_texels", e.painted_texels},
                          {"seconds", e.seconds},
                          {"unpainted", problems},
                          {"mappings", mappings}}
                         .dump(),
                     false);
  c.sendLatest(std::move(frame), kFrameSlot);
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
  SessionSocket(SessionManager& sessions, std::string bearer_token)
      : sessions_(sessions), bearer_token_(std::move(bearer_token)) {}

  UpgradeDecision onUpgrade(const Request& upgrade) override {
    const std::vector<std::string> p = splitPath(sv(upgrade.target()));
    if (p.size() != 4 || p[0] != "v1" || p[1] != "sessions" || p[3] != "ws")
      return UpgradeDecision::reject(http::status::not_found, "no WebSocket here: use /v1/sessions/{id}/ws");
    if (!bearer_token_.empty() && !upgradeCarriesToken(upgrade, bearer_token_))
      return UpgradeDecision::reject(http::status::unauthorized, "this server needs a bearer token");
    if (auto build = sessions_.buildStatus(p[2]); build && !build->done)
      return negotiateSubprotocol(upgrade, protocol::kSubprotocol, false);  // progress until it is ready
    auto s = sessions_.get(p[2]);
    // Owned by another node: accepted, so that the client sees the close code that makes it
    // reconnect (a refused upgrade reaches a browser only as 1006); join() closes it.
    if (!s && !isLeaseRefusal(s.status())) return UpgradeDecision::reject(http::status::not_found, s.status().message());
    return negotiateSubprotocol(upgrade, protocol::kSubprotocol, false);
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
    if (!s && isLeaseRefusal(s.status())) {
      conn->send(json{{"op", "error"}, {"status", 503}, {"message", s.status().message()}}.dump());
      conn->close(kSessionMovedCloseCode, "owned by another node: reconnect");
      return;
    }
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
    sub.on_moved = [weak](const std::string& reason) {
      auto c = weak.lock();
      if (!c) return;
      c->send(json{{"op", "error"}, {"status", 503}, {"message", reason}}.dump());
      c->close(kSessionMovedCloseCode, "moved to another node: reconnect");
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
        std::string msg = protocol::encodeFrameHeader(
            {protocol::FrameOpcode::kMesh, protocol::FrameFormat::kGlbDraco, 0, gate->revision, 0, 0});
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
    // Decoded before the session is locked: a malformed edit costs no lock and no store work.
    auto decoded = protocol::editFromJson(msg);
    if (!decoded)
      return error(static_cast<int>(httpStatus(decoded.status().code())), decoded.status().message(), seq);
    auto ack = session->edit(*decoded, conn->id(), reply);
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
  std::string bearer_token_;
  std::mutex mu_;
  std::map<uint64_t, Joined> joined_;
  std::map<uint64_t, std::pair<std::string, uint64_t>> watching_;  // connection → the build it waits for
};

}  // namespace

std::shared_ptr<WebSocketHandler> makeSessionSocket(SessionManager& sessions, std::string bearer_token) {
  return std::make_shared<SessionSocket>(sessions, std::move(bearer_token));
}

}  // namespace flexi::server
