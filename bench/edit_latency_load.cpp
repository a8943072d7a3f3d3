// Edit-to-frame latency on loopback (issue 4: 24K faces, 19 constraints, 1024² atlas, image-side
// drag; p50 <= 40 ms, p99 <= 100 ms with one client). A scripted load client, not a Google
// Benchmark: it starts the real server in-process (transport, session manager, SQLite store in a
// temporary directory, the renderer `auto` picks), creates a session like a user would (OBJ upload,
// photo, 19 constraints), joins it over a real WebSocket on 127.0.0.1 and drags one constraint:
// each step sends a move_constraint and waits for the atlas frame carrying that edit's revision.
// The latency is from just before the send to the frame's arrival (journal fsync, mapping update,
// paint, PNG encode, WebSocket write included).
//
//   build/bench/edit_latency_load [--edits 200] [--atlas 1024] [--renderer auto|cpu|egl]

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <sstream>
#include <thread>
#include <unistd.h>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/obj_writer.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"
#include "server/app/api.h"
#include "server/store/sqlite_store.h"
#include "server/transport/server.h"

namespace {

using namespace flexi;
using namespace flexi::server;
namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using Clock = std::chrono::steady_clock;

int fail(const std::string& m) {
  std::fprintf(stderr, "edit_latency_load: %s\n", m.c_str());
  return 1;
}

uint64_t revisionOf(const std::string& frame) {
  uint64_t r = 0;
  for (int k = 0; k < 8; ++k) r |= uint64_t(uint8_t(frame[4 + k])) << (8 * k);
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  int edits = 200, atlas = 1024;
  std::string renderer = "auto";
  for (int k = 1; k + 1 < argc; k += 2) {
    if (!std::strcmp(argv[k], "--edits")) edits = std::atoi(argv[k + 1]);
    if (!std::strcmp(argv[k], "--atlas")) atlas = std::atoi(argv[k + 1]);
    if (!std::strcmp(argv[k], "--renderer")) renderer = argv[k + 1];
  }
  auto kind = render::parseRendererKind(renderer);
  if (!kind) return fail(kind.status().message());

  // The scene: 2·128·92 + 2·128 = 23,808 faces, 19 constraints, a 1280x960 photo.
  PhotoSceneOptions so;
  so.segments = 128;
  so.stacks = 92;
  so.num_constraints = 19;
  const PhotoScene scene = makePhotoScene(so);
  const auto dir = std::filesystem::temp_directory_path() / ("flexi_latency_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  if (Status s = writeObj(scene.model, (dir / "model.obj").string()); !s) return fail(s.message());
  std::ifstream in(dir / "model.obj", std::ios::binary);
  std::ostringstream obj;
  obj << in.rdbuf();
  const MipPyramid texture = MipPyramid::build(makeProceduralTexture());
  auto photo = SyntheticPhoto::render(scene.object, scene.model.uvs, scene.model.face_uvs, texture, scene.camera,
                                      {scene.image_width, scene.image_height, 1});
  if (!photo) return fail(photo.status().message());
  auto png = encodeImage(toImage8(photo->image()));
  if (!png) return fail(png.status().message());

  auto store = openSqliteStore((dir / "store").string());
  if (!store) return fail(store.status().message());
  ManagerOptions mo;
  mo.texturing.atlas_size = atlas;
  mo.texturing.renderer.kind = *kind;
  SessionManager sessions(std::move(store).value(), mo);
  Api api(sessions, {});
  ServerOptions opts;
  opts.port = 0;
  Server srv(opts, [&api](Request r) { return api.handle(std::move(r)); }, api.webSocketHandler());
  if (Status s = srv.start(); !s) return fail(s.message());

  auto session = sessions.create(obj.str(), "obj");
  if (!session) return fail(session.status().message());
  auto image = sessions.putImage(std::string_view(reinterpret_cast<const char*>(png->data()), png->size()), "photo");
  if (!image) return fail(image.status().message());
  auto sticker = (*session)->edit({{"op", "add_sticker"}, {"image", image->id}});
  if (!sticker) return fail(sticker.status().message());
  std::string dragged;
  for (const Constraint& c : scene.constraints) {
    auto ack = (*session)->edit({{"op", "add_constraint"},
                                 {"sticker", sticker->created},
                                 {"mesh", {{"vertex", c.mesh.vertex}}},
                                 {"image", {c.image.x(), c.image.y()}}});
    if (!ack) return fail(ack.status().message());
    if (dragged.empty()) dragged = ack->created;
  }
  const Eigen::Vector2d start = scene.constraints[0].image;

  net::io_context ioc;
  websocket::stream<net::ip::tcp::socket> ws(ioc);
  ws.next_layer().connect({net::ip::make_address("127.0.0.1"), srv.port()});
  ws.next_layer().set_option(net::ip::tcp::no_delay(true));  // as a browser does
  ws.set_option(websocket::stream_base::decorator(
      [](websocket::request_type& r) { r.set(beast::http::field::sec_websocket_protocol, "flexistickers.v1"); }));
  ws.handshake("127.0.0.1", "/v1/sessions/" + (*session)->id() + "/ws");
  const uint64_t initial = (*session)->revision();
  std::string renderer_name;
  std::vector<double> paint_ms;  // the server's own sync + paint time, from the "frame" messages
  auto readUntilFrame = [&](uint64_t revision, bool* preview) {
    for (;;) {
      beast::flat_buffer b;
      ws.read(b);
      std::string msg = beast::buffers_to_string(b.data());
      if (!ws.got_binary()) {
        if (renderer_name.empty() && msg.find("\"hello\"") != std::string::npos) {
          const auto pos = msg.find("\"renderer\":\"");
          if (pos != std::string::npos) renderer_name = msg.substr(pos + 12, msg.find('"', pos + 12) - pos - 12);
        }
        if (msg.find("\"op\":\"frame\"") != std::string::npos) {
          const auto j = nlohmann::json::parse(msg, nullptr, false);
          if (j.is_object() && j.contains("seconds")) paint_ms.push_back(1000.0 * j["seconds"].get<double>());
        }
        continue;
      }
      if (msg.size() >= 16 && msg[0] == 1 && revisionOf(msg) >= revision) {
        if (preview) *preview = msg[2] & 1;
        return;
      }
    }
  };
  readUntilFrame(initial, nullptr);  // the join frame

  std::vector<double> ms;
  int previews = 0;
  for (int k = 0; k < edits; ++k) {
    const double dx = 3.0 * ((k % 40) - 20), dy = 1.5 * ((k % 16) - 8);
    const nlohmann::json edit = {{"op", "move_constraint"},
                                 {"sticker", sticker->created},
                                 {"constraint", dragged},
                                 {"image", {start.x() + dx, start.y() + dy}},
                                 {"seq", k}};
    const auto t0 = Clock::now();
    ws.write(net::buffer(edit.dump()));
    bool preview = false;
    readUntilFrame(initial + k + 1, &preview);
    ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    previews += preview;
  }
  ws.close(websocket::close_code::normal);
  srv.stop();
  std::sort(ms.begin(), ms.end());
  auto pct = [&](double p) { return ms[std::min(ms.size() - 1, size_t(p * (ms.size() - 1) + 0.5))]; };
  const double mean = std::accumulate(ms.begin(), ms.end(), 0.0) / ms.size();
  std::printf("edit-to-frame latency, %d image-side drag edits, %d faces, %zu constraints, %dx%d atlas (%d frames at "
              "half resolution), renderer %s, %u hardware threads:\n",
              edits, scene.model.numFaces(), scene.constraints.size(), atlas, atlas, previews, renderer_name.c_str(),
              std::thread::hardware_concurrency());
  std::printf("  p50 %.1f ms  p90 %.1f ms  p99 %.1f ms  max %.1f ms  mean %.1f ms\n", pct(0.5), pct(0.9), pct(0.99),
              ms.back(), mean);
  if (!paint_ms.empty()) {
    std::sort(paint_ms.begin(), paint_ms.end());
    std::printf("  of which the server's sync + paint: p50 %.1f ms (the rest: journal fsync, encode, transport)\n",
                paint_ms[paint_ms.size() / 2]);
  }
  std::filesystem::remove_all(dir);
  return 0;
}
