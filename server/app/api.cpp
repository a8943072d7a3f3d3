// The REST routes of server/app/api.h as a table: each route is a verb, a path pattern and one
// short handler. dispatch() matches the path, answers 405 (with Allow) for a known path with an
// unknown method, checks the bearer token and, for session routes, that the session exists and is
// built, then calls the handler with the path's parameters.
#include "server/app/api.h"

#include <algorithm>
#include <fstream>
#include <sstream>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "protocol/edit_json.h"
#include "server/app/texture_route.h"

namespace flexi::server {

using nlohmann::json;

struct Api::Call {
  const Request& req;
  std::vector<std::string> params;  // the {parameters} of the route's pattern, in order
  std::shared_ptr<LiveSession> session;  // Needs::kSession: the session {id}
  std::string_view target() const { return sv(req.target()); }
  std::string query(const std::string& name) const { return queryParam(target(), name); }
};

namespace {

// The media type of a stored image from its first bytes (assets are stored without one).
std::string imageMediaType(std::string_view bytes) {
  const std::string format = imageFormatFromMagic(bytes);
  if (format == "png" || format == "jpeg" || format == "gif" || format == "webp" || format == "tiff" || format == "bmp")
    return "image/" + format;
  return "application/octet-stream";
}

// The parameters of `path` for a pattern's segments ({"v1", "sessions", "{id}"} and {"v1",
// "sessions", "x"} → {"x"}), nullopt when it does not match.
std::optional<std::vector<std::string>> matchPattern(const std::vector<std::string>& want,
                                                     const std::vector<std::string>& path) {
  if (want.size() != path.size()) return std::nullopt;
  std::vector<std::string> params;
  for (size_t k = 0; k < want.size(); ++k) {
    if (want[k].front() == '{') {
      params.push_back(path[k]);
    } else if (want[k] != path[k]) {
      return std::nullopt;
    }
  }
  return params;
}

}  // namespace

const std::vector<Api::Route>& Api::routes() {
  using enum http::verb;
  static const std::vector<Route> table = {
      {get, "/healthz", Needs::kNothing, &Api::healthz},
      {get, "/readyz", Needs::kNothing, &Api::readyz},
      {get, "/metrics", Needs::kNothing, &Api::metrics},
      {get, "/v1/openapi.json", Needs::kToken, &Api::openapi},
      {post, "/v1/texture", Needs::kToken, &Api::texture},
      {get, "/v1/demo", Needs::kToken, &Api::demo},
      {post, "/v1/sessions", Needs::kToken, &Api::createSession},
      {get, "/v1/sessions/{id}", Needs::kSession, &Api::getSession},
      {delete_, "/v1/sessions/{id}", Needs::kToken, &Api::deleteSession},
      {post, "/v1/sessions/{id}/images", Needs::kSession, &Api::postImage},
      {get, "/v1/sessions/{id}/images/{asset}", Needs::kSession, &Api::getImage},
      {post, "/v1/sessions/{id}/edits", Needs::kSession, &Api::postEdit},
      {post, "/v1/sessions/{id}/undo", Needs::kSession, &Api::undo},
      {post, "/v1/sessions/{id}/redo", Needs::kSession, &Api::redo},
      {post, "/v1/sessions/{id}/stickers", Needs::kSession, &Api::addSticker},
      {patch, "/v1/sessions/{id}/stickers/{s}", Needs::kSession, &Api::updateSticker},
      {delete_, "/v1/sessions/{id}/stickers/{s}", Needs::kSession, &Api::removeSticker},
      {post, "/v1/sessions/{id}/stickers/{s}/constraints", Needs::kSession, &Api::addConstraint},
      {patch, "/v1/sessions/{id}/stickers/{s}/constraints/{c}", Needs::kSession, &Api::moveConstraint},
      {delete_, "/v1/sessions/{id}/stickers/{s}/constraints/{c}", Needs::kSession, &Api::deleteConstraint},
      {get, "/v1/sessions/{id}/atlas", Needs::kSession, &Api::atlas},
      {get, "/v1/sessions/{id}/model.glb", Needs::kSession, &Api::modelGlb},
      {get, "/v1/sessions/{id}/model.zip", Needs::kSession, &Api::modelZip},
      {get, "/v1/sessions/{id}/mapping", Needs::kSession, &Api::mapping},
  };
  return table;
}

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
  ws_ = makeSessionSocket(sessions_, options_.bearer_token);
}

std::shared_ptr<WebSocketHandler> Api::webSocketHandler() { return ws_; }

HttpResponse Api::handle(Request req) {
  metrics_.requests.fetch_add(1);
  HttpResponse r = dispatch(req);
  if (const auto* res = std::get_if<Response>(&r); res && res->result_int() >= 400) metrics_.errors.fetch_add(1);
  return r;
}

HttpResponse Api::dispatch(const Request& req) {
  const std::vector<std::string> path = splitPath(sv(req.target()));
  const http::verb method = req.method() == http::verb::head ? http::verb::get : req.method();
  const Route* route = nullptr;
  std::vector<std::string> params;
  std::vector<http::verb> allowed;  // of the routes whose pattern matches
  // The patterns' segments, split once (routes() is a constant table).
  static const std::vector<std::vector<std::string>> segments = [] {
    std::vector<std::vector<std::string>> out;
    for (const Route& r : routes()) out.push_back(splitPath(r.pattern));
    return out;
  }();
  for (size_t k = 0; k < routes().size(); ++k) {
    const Route& r = routes()[k];
    auto p = matchPattern(segments[k], path);
    if (!p) continue;
    allowed.push_back(r.verb);
    if (r.verb == method && !route) {
      route = &r;
      params = std::move(*p);
    }
  }
  if (allowed.empty()) {
    if (static_files_ && (path.empty() || path[0] != "v1")) return static_files_->serve(req);
    return problemResponse(req, http::status::not_found, "no such resource: " + std::string(sv(req.target())));
  }
  if (!route) {
    std::string allow;
    for (http::verb v : allowed) {
      allow += (allow.empty() ? "" : ", ") + std::string(http::to_string(v));
      if (v == http::verb::get) allow += ", HEAD";
    }
    Response r = problemResponse(req, http::status::method_not_allowed,
                                 "method not allowed here: " + std::string(http::to_string(req.method())) +
                                     " (allowed: " + allow + ")");
    r.set(http::field::allow, allow);
    return r;
  }
  if (route->needs != Needs::kNothing && !options_.bearer_token.empty() &&
      !bearerTokenMatches(sv(req[http::field::authorization]), options_.bearer_token)) {
    Response r = problemResponse(req, http::status::unauthorized, "this server needs a bearer token");
    r.set(http::field::www_authenticate, "Bearer");
    return r;
  }
  Call call{req, std::move(params), nullptr};
  if (route->needs == Needs::kSession) {
    const std::string& id = call.params[0];
    if (auto build = sessions_.buildStatus(id); build) {
      if (!build->done) {
        // A session being built (POST /v1/sessions?async=1): its progress, and nothing else yet.
        if (route->handler != &Api::getSession)
          return problemResponse(req, http::status::conflict, "the session is still being built (GET it for progress)");
        return jsonResponse(
            req, http::status::accepted,
            {{"id", id}, {"status", "building"}, {"stage", build->stage}, {"fraction", build->fraction}});
      }
      if (!build->error.isOk())
        return problemResponse(req,
                               Status(build->error.code(), "building the session failed: " + build->error.message()));
    }
    auto found = sessions_.get(id);
    if (!found) return problemResponse(req, found.status());
    call.session = std::move(found).value();
  }
  return (this->*route->handler)(call);
}

// ---- Operational routes ----------------------------------------------------------------------

Response Api::healthz(Call& call) { return makeTextResponse(call.req, http::status::ok, "ok\n"); }

Response Api::readyz(Call& call) {
  if (draining_) {
    Response r = problemResponse(call.req, http::status::service_unavailable, "draining: this server is stopping");
    r.set(http::field::retry_after, "1");
    return r;
  }
  // Ready means able to acknowledge edits: the store takes a write that reaches the disk (a full
  // or read-only data directory, a database that is down, all make this 503). Checked at most once
  // a second however often the balancer asks.
  Status writable;
  {
    std::lock_guard<std::mutex> lock(ready_mu_);
    const auto now = std::chrono::steady_clock::now();
    if (!ready_checked_ || now - *ready_checked_ >= std::chrono::seconds(1)) {
      ready_status_ = sessions_.store().checkWritable();
      ready_checked_ = now;
    }
    writable = ready_status_;
  }
  if (!writable) {
    Response r = problemResponse(call.req, http::status::service_unavailable, "storage: " + writable.message());
    r.set(http::field::retry_after, "5");
    return r;
  }
  return makeTextResponse(call.req, http::status::ok, "ready\n");
}

Response Api::metrics(Call& call) { return metrics_.render(call.req, sessions_, transport_); }

Response Api::openapi(Call& call) {
  if (openapi_.empty()) return problemResponse(call.req, http::status::not_found, "no OpenAPI document configured");
  return makeTextResponse(call.req, http::status::ok, openapi_, "application/json");
}

Response Api::texture(Call& call) { return textureOneShot(call.req, sessions_); }

Response Api::demo(Call& call) {
  // Where the web client goes when opened without ?session=.
  if (options_.demo_session.empty())
    return problemResponse(call.req, http::status::not_found,
                           "this server has no demo session (started with --no-demo)");
  return jsonResponse(call.req, http::status::ok, {{"session", options_.demo_session}});
}

// ---- Sessions ------------------------------------------------------------------------------------

Response Api::createSession(Call& call) {
  const Request& req = call.req;
  if (sessions_.atSessionLimit()) {
    Response r = problemResponse(
        req, http::status::service_unavailable,
        "this server holds its maximum of " + std::to_string(sessions_.options().max_sessions) + " sessions");
    r.set(http::field::retry_after, "3600");
    return r;
  }
  std::string format = call.query("format");
  if (format.empty()) format = std::string(sv(req["X-Filename"]));
  if (call.query("async") == "1") {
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

Response Api::getSession(Call& call) { return jsonResponse(call.req, http::status::ok, call.session->describe()); }

Response Api::deleteSession(Call& call) {
  // An asset pipeline's cleanup: journal, snapshots and the assets no other session uses go;
  // connected clients are closed with the reason.
  const std::string& id = call.params[0];
  if (id == options_.demo_session)
    return problemResponse(call.req, http::status::forbidden, "the demo session cannot be deleted");
  if (Status st = sessions_.remove(id, "the session was deleted"); !st) return problemResponse(call.req, st);
  return makeTextResponse(call.req, http::status::no_content, "");
}

Response Api::postImage(Call& call) {
  auto image = sessions_.putImage(call.req.body(), "image", call.session->id());
  if (!image) return problemResponse(call.req, image.status());
  return jsonResponse(call.req, http::status::created,
                      {{"image", image->id}, {"width", image->width}, {"height", image->height}});
}

Response Api::getImage(Call& call) {
  // A sticker's photo or mask, for clients that show it. Only assets this session's stickers use:
  // asset ids are content hashes, and other sessions' photos are not this client's business.
  const std::string& asset_id = call.params[1];
  const SessionState state = call.session->state();
  const bool used = std::any_of(state.stickers.begin(), state.stickers.end(),
                                [&](const StickerSpec& s) { return s.image == asset_id || s.mask == asset_id; });
  if (!used)
    return problemResponse(call.req, http::status::not_found, "no sticker of this session uses the image " + asset_id);
  auto asset = sessions_.store().getAsset(asset_id);
  if (!asset) return problemResponse(call.req, asset.status());
  const std::string type = imageMediaType(asset->bytes);  // before the bytes are moved out
  Response r = binaryResponse(call.req, std::move(asset->bytes), type);
  r.set(http::field::cache_control, "private, max-age=31536000, immutable");  // content-addressed
  return r;
}

// ---- Edits: every route below is one edit (protocol/edit.h) through LiveSession::edit, which
// journals it and broadcasts its state to the session's WebSocket clients -----------------------------

Response Api::editAnswer(Call& call, const json& edit, http::status created_status) {
  // Decoded here, before the session is locked: a malformed edit costs no lock and no store work.
  auto decoded = protocol::editFromJson(edit);
  if (!decoded) return problemResponse(call.req, decoded.status());
  auto ack = call.session->edit(*decoded, "rest");
  if (!ack) return problemResponse(call.req, ack.status());
  metrics_.edits.fetch_add(1);
  json body = {{"revision", ack->revision}};
  if (!ack->created.empty()) body["created"] = ack->created;
  if (ack->repeated) {
    body["repeated"] = true;
    return jsonResponse(call.req, http::status::ok, body);  // nothing changed, nothing created now
  }
  return jsonResponse(call.req, created_status, body);
}

namespace {
// The body as the edit's fields ({} when empty), with `op` and the path's ids set.
Expected<json> editFields(const Request& req, const char* op, std::initializer_list<std::pair<const char*, std::string>> ids) {
  auto body = req.body().empty() ? Expected<json>(json::object()) : parseJsonBody(req);
  if (!body) return body;
  json edit = std::move(body).value();
  edit["op"] = op;
  for (const auto& [field, value] : ids) edit[field] = value;
  return edit;
}
}  // namespace

Response Api::postEdit(Call& call) {
  auto body = parseJsonBody(call.req);
  if (!body) return problemResponse(call.req, body.status());
  return editAnswer(call, *body, http::status::ok);
}

Response Api::undo(Call& call) { return editAnswer(call, {{"op", "undo"}}, http::status::ok); }
Response Api::redo(Call& call) { return editAnswer(call, {{"op", "redo"}}, http::status::ok); }

Response Api::addSticker(Call& call) {
  auto edit = editFields(call.req, "add_sticker", {});
  if (!edit) return problemResponse(call.req, edit.status());
  return editAnswer(call, *edit, http::status::created);
}

Response Api::updateSticker(Call& call) {
  auto edit = editFields(call.req, "update_sticker", {{"sticker", call.params[1]}});
  if (!edit) return problemResponse(call.req, edit.status());
  return editAnswer(call, *edit, http::status::ok);
}

Response Api::removeSticker(Call& call) {
  return editAnswer(call, {{"op", "remove_sticker"}, {"sticker", call.params[1]}}, http::status::ok);
}

Response Api::addConstraint(Call& call) {
  auto edit = editFields(call.req, "add_constraint", {{"sticker", call.params[1]}});
  if (!edit) return problemResponse(call.req, edit.status());
  return editAnswer(call, *edit, http::status::created);
}

Response Api::moveConstraint(Call& call) {
  auto edit = editFields(call.req, "move_constraint", {{"sticker", call.params[1]}, {"constraint", call.params[2]}});
  if (!edit) return problemResponse(call.req, edit.status());
  return editAnswer(call, *edit, http::status::ok);
}

Response Api::deleteConstraint(Call& call) {
  return editAnswer(call, {{"op", "delete_constraint"}, {"sticker", call.params[1]}, {"constraint", call.params[2]}},
                    http::status::ok);
}

// ---- What a session produces ---------------------------------------------------------------------

Response Api::atlas(Call& call) {
  auto rendered = call.session->renderNow();
  if (!rendered) return problemResponse(call.req, rendered.status());
  const std::string format = call.query("format");
  if (!format.empty() && format != "png" && format != "jpeg")
    return problemResponse(call.req, http::status::bad_request, "format: expected png or jpeg");
  Image8 atlas = std::move(rendered->frame.atlas);
  if (const std::string size = call.query("size"); !size.empty()) {
    const int n = std::atoi(size.c_str());
    if (n < 1 || n > atlas.width || size.find_first_not_of("0123456789") != std::string::npos)
      return problemResponse(call.req, http::status::bad_request, "size: expected 1.." + std::to_string(atlas.width));
    atlas = toImage8(resizeLinear(toLinear(atlas), n, std::max(1, int(int64_t(atlas.height) * n / atlas.width))));
  }
  ImageWriteOptions wo;
  wo.format = format == "jpeg" ? ImageFileFormat::kJpeg : ImageFileFormat::kPng;
  auto bytes = encodeImage(atlas, wo);
  if (!bytes) return problemResponse(call.req, bytes.status());
  Response r = binaryResponse(call.req, std::string(bytes->begin(), bytes->end()),
                              format == "jpeg" ? "image/jpeg" : "image/png");
  r.set("X-Revision", std::to_string(rendered->revision));
  return r;
}

Response Api::modelGlb(Call& call) {
  auto glb = call.session->exportGlb(call.query("draco") == "1");
  if (!glb) return problemResponse(call.req, glb.status());
  return binaryResponse(call.req, std::string(glb->begin(), glb->end()), "model/gltf-binary");
}

Response Api::modelZip(Call& call) {
  auto zip = call.session->exportObjZip();
  if (!zip) return problemResponse(call.req, zip.status());
  Response r = binaryResponse(call.req, std::move(*zip), "application/zip");
  r.set(http::field::content_disposition, "attachment; filename=\"model.zip\"");
  return r;
}

Response Api::mapping(Call& call) {
  auto m = call.session->mappingJson(call.query("sticker"));
  if (!m) return problemResponse(call.req, m.status());
  return jsonResponse(call.req, http::status::ok, *m);
}

}  // namespace flexi::server
