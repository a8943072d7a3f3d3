#include "cli/serve_command.h"

#include <cstdio>
#include <filesystem>

#include "server/app/api.h"
#include "server/app/demo_session.h"
#include "server/store/sqlite_store.h"
#include "server/transport/server.h"

namespace flexi::cli {

int runServe(const ServeArgs& a) {
  auto fail = [](const std::string& m) {
    std::fprintf(stderr, "flexistickers: error: %s\n", m.c_str());
    return 1;
  };
  if (a.port < 0 || a.port > 65535) return fail("--port must be 0..65535");
  auto kind = render::parseRendererKind(a.renderer);
  if (!kind) return fail("--renderer: " + kind.status().message());
  auto opened = server::openSqliteStore(a.data);
  if (!opened) return fail("--data " + a.data + ": " + opened.status().message());
  std::shared_ptr<server::SessionStore> store = std::move(opened).value();

  server::ManagerOptions mo;
  mo.texturing.atlas_size = a.atlas_size;
  mo.texturing.renderer.kind = *kind;
  mo.max_mesh_faces = a.max_faces;
  mo.max_live_sessions = static_cast<size_t>(std::max(1, a.max_sessions));
  mo.render_threads = a.render_threads;
  server::SessionManager sessions(store, mo);

  server::ApiOptions ao;
  ao.bearer_token = a.token;
  ao.web_root = a.web;
  if (ao.web_root.empty() && std::filesystem::is_directory(FLEXI_WEB_CLIENT_DIR)) ao.web_root = FLEXI_WEB_CLIENT_DIR;
  ao.openapi_path = std::string(FLEXI_PROTOCOL_DIR) + "/openapi.json";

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
  server::Api api(sessions, ao);

  server::ServerOptions so;
  so.host = a.host;
  so.port = static_cast<uint16_t>(a.port);
  so.worker_threads = std::max(1, a.workers);
  so.max_body_bytes = static_cast<uint64_t>(a.max_upload_bytes);
  so.allowed_origins = a.origins;
  so.ws_messages_per_second = a.messages_per_second;
  so.ws_message_burst = a.messages_per_second;
  server::Server srv(
      so, [&api](server::Request r) { return api.handle(std::move(r)); }, api.webSocketHandler());
  if (Status st = srv.start(); !st) return fail(st.message());
  api.setTransportMetrics([&srv] { return srv.metrics(); });
  srv.stopOnSignals();
  const std::string base = "http://" + (a.host.find(':') != std::string::npos ? "[" + a.host + "]" : a.host) + ":" +
                           std::to_string(srv.port());
  std::fprintf(stderr, "flexistickers: serving on %s (store %s, renderer %s)\n", base.c_str(), a.data.c_str(),
               a.renderer.c_str());
  if (!demo.empty())
    std::fprintf(stderr, "demo session: %s/?session=%s  (REST: %s/v1/sessions/%s)\n", base.c_str(), demo.c_str(),
                 base.c_str(), demo.c_str());
  std::fflush(stderr);
  srv.wait();
  std::fprintf(stderr, "flexistickers: stopping\n");
  srv.stop();
  return 0;
}

}  // namespace flexi::cli
