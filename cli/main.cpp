// flexistickers — command-line front end of the texturing engine.
//
//   flexistickers map  --mesh MESH --constraints C.json [--mode M] [--alpha A] [--beta B] --out mapping.json
//   flexistickers texture --mesh MESH --image IMG --constraints C.json --out model.glb [options]
//   flexistickers demo --out DIR [--scene cylinder|mug]   (writes a generated photographed-object case)
//
// Any bad input ends with a non-zero exit code and one line on stderr.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>

#include "cli/serve_command.h"
#include "cli/texture_command.h"
#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "core/io/obj_writer.h"
#include "core/mapping/mapping_solver.h"
#include "core/synthetic/mug_scene.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"
#include "protocol/constraints_json.h"
#include "protocol/mapping_json.h"
#include "server/app/demo_session.h"

namespace {

using namespace flexi;

// A --mode help text: the names parseMappingMode accepts and the default, from core's one list
// (kAllMappingModes, kDefaultMappingMode), so that the help cannot drift from what is accepted.
std::string modeHelp(const std::string& prefix, const std::string& first_default) {
  std::string names;
  for (MappingMode m : kAllMappingModes) names += (names.empty() ? "" : " | ") + std::string(toString(m));
  return prefix + names + " (default: " + first_default + ", else " + toString(kDefaultMappingMode) + ")";
}

int fail(const std::string& message) {
  std::cerr << "flexistickers: error: " << message << "\n";
  return 1;
}

Status writeText(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  if (!out) return ioError(path + ": cannot open for writing");
  out << text;
  out.close();
  if (!out) return ioError(path + ": write failed");
  return Status::ok();
}

struct MapArgs {
  std::string mesh, constraints, out, mode;
  double alpha = 1e-3, beta = 2.0;
  bool cameras = false, quiet = false;
};

int runMap(const MapArgs& a) {
  const auto t0 = std::chrono::steady_clock::now();
  auto mesh = readMesh(a.mesh);
  if (!mesh) return fail(mesh.status().message());
  auto set = protocol::readConstraintSet(a.constraints);
  if (!set) return fail(set.status().message());
  MappingMode mode = set->mode.value_or(kDefaultMappingMode);
  if (!a.mode.empty()) {
    auto parsed = parseMappingMode(a.mode);
    if (!parsed) return fail("--mode: " + parsed.status().message());
    mode = *parsed;
  }
  const Status in_mesh = protocol::validateAgainstMesh(*set, mesh->numVertices(), mesh->numFaces());
  if (!in_mesh) return fail(a.constraints + ": " + in_mesh.message());

  MappingOptions options;
  options.weights.alpha = a.alpha;
  options.weights.beta = a.beta;
  auto solver = MappingSolver::create(*mesh, options);
  if (!solver) return fail(a.mesh + ": " + solver.status().message());
  const auto t1 = std::chrono::steady_clock::now();
  if (Status s = solver->setConstraints(set->constraints); !s) return fail(a.constraints + ": " + s.message());
  const double distance_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  auto mapping = solver->solve(mode);
  if (!mapping) return fail(mapping.status().message());

  protocol::MappingJsonOptions jo;
  jo.cameras = a.cameras;
  jo.distance_seconds = distance_seconds;
  // How far the heat method was from the straight-line and edge-graph bounds before they were
  // enforced (core/geodesic/heat_distance.h): one more solve of the columns, outside the timings.
  std::vector<SurfacePoint> sources;
  for (const Constraint& c : solver->constraints()) sources.push_back(solver->welded().toWelded(c.mesh));
  std::vector<DistanceBoundReport> reports;
  solver->geodesics().distances(sources, &reports);
  DistanceBoundReport bounds;
  for (const DistanceBoundReport& r : reports) bounds += r;
  jo.geodesic_bound_violations = bounds.violationFraction();
  jo.geodesic_gross_violations = bounds.grossFraction();
  if (bounds.unreliable()) {
    char line[320];
    std::snprintf(line, sizeof line,
                  "geodesic distances are unreliable on this mesh: at %.1f%% of vertex/constraint pairs the heat "
                  "method was off by more than 10%% from a bound (straight line or edge graph) and was set to it",
                  100.0 * bounds.grossFraction());
    jo.geodesic_warning = line;
    std::fprintf(stderr, "flexistickers: warning: %s: %s\n", a.mesh.c_str(), line);
  }
  if (Status s = writeText(a.out, protocol::toJson(**mapping, jo).dump() + "\n"); !s) return fail(s.message());
  if (!a.quiet) {
    const MappingStats& st = (*mapping)->stats;
    std::fprintf(stderr,
                 "mapped %d vertices (%d faces) with %d constraints, mode %s: distances %.1f ms, mapping %.1f ms, "
                 "total %.1f ms; constraint error max %.3g px\n",
                 mesh->numVertices(), mesh->numFaces(), st.num_constraints, toString(mode), 1e3 * distance_seconds,
                 1e3 * st.seconds, 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(),
                 st.constraint_error_max);
    std::fprintf(stderr, "wrote %s\n", a.out.c_str());
  }
  return 0;
}

// The mug case (the server's demo session, paper Fig. 12) or the cylinder case (the tests' and
// benchmarks' ground-truth scene).
int runDemo(const std::string& dir, const std::string& which) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return fail(dir + ": cannot create directory: " + ec.message());
  const bool mug = which == "mug";
  const MugSceneOptions mug_options;
  const PhotoScene scene = mug ? makeMugScene(mug_options) : makePhotoScene();
  const std::string mesh_path = (std::filesystem::path(dir) / "model.obj").string();
  const std::string c_path = (std::filesystem::path(dir) / "constraints.json").string();
  if (Status s = writeObj(scene.model, mesh_path); !s) return fail(s.message());
  protocol::ConstraintSet set;
  set.mode = mug ? MappingMode::kAffine : MappingMode::kSimilarity;
  set.constraints = scene.constraints;
  set.ids.assign(scene.constraints.size(), "");
  if (Status s = writeText(c_path, protocol::toJson(set).dump(2) + "\n"); !s) return fail(s.message());
  // The "photo": the object, carrying a procedural texture through the model's UVs, seen by the
  // scene's pinhole camera.
  const std::string photo_path = (std::filesystem::path(dir) / "photo.png").string();
  const MipPyramid texture =
      MipPyramid::build(mug ? makeMugTexture(mugTextureOptions(mug_options)) : makeProceduralTexture());
  PhotoRenderOptions po = mug ? mugPhotoRenderOptions(scene) : PhotoRenderOptions{};
  po.width = scene.image_width;
  po.height = scene.image_height;
  auto photo = SyntheticPhoto::render(scene.object, scene.model.uvs, scene.model.face_uvs, texture, scene.camera, po);
  if (!photo) return fail("demo photo: " + photo.status().message());
  if (Status s = writeImage(toImage8(photo->image()), photo_path); !s) return fail(s.message());
  if (mug) {
    // The photographed mug's silhouette, for `texture --mask` (the backdrop is never painted).
    const std::string mask_path = (std::filesystem::path(dir) / "mask.png").string();
    if (Status s = writeImage(server::demoSilhouetteMask(*photo), mask_path); !s) return fail(s.message());
    std::fprintf(stderr,
                 "demo case: a %d-face mug and %zu constraints from a %dx%d perspective photo of a wider, flared, "
                 "printed mug\nwrote %s, %s, %s and %s\n",
                 scene.model.numFaces(), scene.constraints.size(), scene.image_width, scene.image_height,
                 mesh_path.c_str(), c_path.c_str(), photo_path.c_str(), mask_path.c_str());
    return 0;
  }
  std::fprintf(stderr,
               "demo case: a %d-face cylinder and %zu constraints from a %dx%d perspective photo of a tapered, bent "
               "cylinder\nwrote %s, %s and %s\n",
               scene.model.numFaces(), scene.constraints.size(), scene.image_width, scene.image_height,
               mesh_path.c_str(), c_path.c_str(), photo_path.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"FlexiStickers: texture 3D models from casual photographs"};
  app.require_subcommand(1);
  app.failure_message([](const CLI::App*, const CLI::Error& e) { return std::string(e.what()) + "\n"; });

  MapArgs map;
  CLI::App* map_cmd = app.add_subcommand("map", "Recover the per-vertex mapping of a mesh into a photo");
  map_cmd->add_option("--mesh", map.mesh, "Mesh file (.obj .ply .off .gltf .glb .drc)")->required();
  map_cmd
      ->add_option("--constraints", map.constraints, "Constraint set (JSON, protocol/schemas/constraints.schema.json)")
      ->required();
  map_cmd->add_option("--mode", map.mode, modeHelp("", "the file's"));
  map_cmd->add_option("--alpha", map.alpha, "Weight offset alpha of w = 1/(alpha + D^beta)")->capture_default_str();
  map_cmd->add_option("--beta", map.beta, "Weight exponent beta")->capture_default_str();
  map_cmd->add_option("--out", map.out, "Output mapping JSON (protocol/schemas/mapping.schema.json)")->required();
  map_cmd->add_flag("--cameras", map.cameras, "Also write the per-vertex local cameras");
  map_cmd->add_flag("--quiet", map.quiet, "No summary on stderr");

  cli::TextureArgs tex;
  CLI::App* tex_cmd =
      app.add_subcommand("texture", "Paint a texture atlas from photos (stickers) and write the textured model");
  tex_cmd->add_option("--mesh", tex.mesh, "Mesh file (.obj .ply .off .gltf .glb .drc)")->required();
  tex_cmd->add_option("--image", tex.image, "Photo of the first sticker (PNG, JPEG, TIFF, EXR, WebP, ...)");
  tex_cmd->add_option("--constraints", tex.constraints, "Constraints of the first sticker (JSON)");
  tex_cmd->add_option("--sticker", tex.stickers, "Another sticker: IMAGE CONSTRAINTS.json (repeatable)")
      ->expected(2)
      ->take_all();
  tex_cmd->add_option("--out", tex.out, "Textured model: .glb (atlas embedded) or .obj (+ .mtl + texture)")->required();
  tex_cmd->add_option("--atlas-out", tex.atlas_out, "Also write the atlas (PNG; alpha = sticker coverage)");
  tex_cmd->add_option("--atlas-size", tex.atlas_size, "Atlas width = height in texels, 256..8192")
      ->capture_default_str();
  tex_cmd->add_option("--renderer", tex.renderer, "auto | egl | cpu (auto: EGL when a context can be made)")
      ->capture_default_str();
  tex_cmd->add_option("--mode", tex.mode, modeHelp("Mapping mode for every sticker: ", "each file's"));
  tex_cmd->add_flag("--no-dbuffer", tex.no_dbuffer, "Paint wherever T lands in the photo (no D-Buffer test)");
  tex_cmd->add_flag("--no-local-cull", tex.no_local_cull,
                    "No culling by the local cameras' viewing directions (the paper's D-Buffer alone)");
  tex_cmd
      ->add_option("--cull-cos", tex.cull_cos,
                   "Local culling: paint where the surface faces the local camera by more than this cosine")
      ->capture_default_str();
  std::vector<std::string> mask_values;
  CLI::Option* mask_opt =
      tex_cmd->add_option("--mask", mask_values,
                          "Mask image of the sticker given just before it (--image or --sticker): alpha, or else grey, "
                          "0 = not painted; same size as its photo (repeatable)");
  tex_cmd->add_flag("--draco", tex.draco, "Compress the GLB's mesh with Draco (KHR_draco_mesh_compression)");
  tex_cmd->add_option("--texture-format", tex.texture_format, "Embedded atlas encoding: png | jpeg")
      ->capture_default_str();
  tex_cmd->add_flag("--regenerate-atlas", tex.regenerate_atlas, "Ignore the mesh's own UVs and generate an atlas");
  tex_cmd
      ->add_option("--dbuffer-max-side", tex.dbuffer_max_side,
                   "Cap of the D-Buffer's longer side in pixels (0: the photo's resolution)")
      ->capture_default_str();
  tex_cmd
      ->add_option("--max-image-pixels", tex.max_image_pixels,
                   "Refuse images whose header claims more pixels (decompression bombs)")
      ->capture_default_str();
  tex_cmd->add_flag("--quiet", tex.quiet, "No summary on stderr");

  cli::ServeArgs serve;
  CLI::App* serve_cmd =
      app.add_subcommand("serve", "Run the texturing server: REST API, WebSocket protocol and web client on one port");
  serve_cmd->add_option("--host", serve.host, "Address to listen on")->envname("FLEXI_HOST")->capture_default_str();
  serve_cmd->add_option("--port", serve.port, "TCP port (0: any free one)")
      ->envname("FLEXI_PORT")
      ->capture_default_str();
  serve_cmd->add_option("--data", serve.data, "Directory of the embedded session store (SQLite)")
      ->envname("FLEXI_DATA")
      ->capture_default_str();
  serve_cmd
      ->add_option("--store", serve.store,
                   "Shared session store instead of SQLite in --data: a PostgreSQL connection URI, "
                   "postgresql://user@host:port/db (password: ~/.pgpass or PGPASSFILE)")
      ->envname("FLEXI_STORE");
  serve_cmd
      ->add_option("--node-id", serve.node_id,
                   "This node's id in the session leases (stable across restarts where names are stable, "
                   "unique among the nodes of one store); default: hostname-pid with --store, \"local\" with --data")
      ->envname("FLEXI_NODE_ID");
  serve_cmd
      ->add_option("--lease-seconds", serve.lease_seconds,
                   "Seconds a session's lease lasts: after a node dies, another takes its sessions over once "
                   "it expired (renewed every third of it)")
      ->envname("FLEXI_LEASE_SECONDS")
      ->capture_default_str();
  serve_cmd
      ->add_option("--web", serve.web, "Directory of the web client's files (default: the build's web_client/dist)")
      ->envname("FLEXI_WEB");
  serve_cmd->add_option("--token", serve.token, "Bearer token required by the REST API (default: none)")
      ->envname("FLEXI_TOKEN");
  serve_cmd
      ->add_option("--allow-origin", serve.origins, "Origin allowed to open a WebSocket (repeatable; default: any)")
      ->envname("FLEXI_ALLOW_ORIGINS")
      ->delimiter(',');
  serve_cmd->add_option("--renderer", serve.renderer, "auto | egl | cpu")
      ->envname("FLEXI_RENDERER")
      ->capture_default_str();
  serve_cmd->add_option("--atlas-size", serve.atlas_size, "Atlas size of new sessions")
      ->envname("FLEXI_ATLAS_SIZE")
      ->capture_default_str();
  serve_cmd->add_option("--workers", serve.workers, "Request handler threads")
      ->envname("FLEXI_WORKERS")
      ->capture_default_str();
  serve_cmd->add_option("--render-threads", serve.render_threads, "Painter threads shared by all sessions (0: one per hardware thread)")
      ->envname("FLEXI_RENDER_THREADS")
      ->capture_default_str();
  serve_cmd->add_option("--max-upload-bytes", serve.max_upload_bytes, "Largest request body")
      ->envname("FLEXI_MAX_UPLOAD_BYTES")
      ->capture_default_str();
  serve_cmd->add_option("--max-faces", serve.max_faces, "Largest mesh accepted, in faces")
      ->envname("FLEXI_MAX_FACES")
      ->capture_default_str();
  serve_cmd->add_option("--max-sessions", serve.max_sessions, "Sessions kept in memory (others reload on demand)")
      ->envname("FLEXI_MAX_SESSIONS")
      ->capture_default_str();
  serve_cmd
      ->add_option("--messages-per-second", serve.messages_per_second, "WebSocket messages per second per connection")
      ->envname("FLEXI_MESSAGES_PER_SECOND")
      ->capture_default_str();
  serve_cmd->add_flag("--no-demo", serve.no_demo, "Do not create the demo session on an empty store")
      ->envname("FLEXI_NO_DEMO");
  serve_cmd
      ->add_option("--session-ttl", serve.session_ttl,
                   "Delete sessions idle (no edit, nobody connected) for longer than this: seconds or 90s, 15m, "
                   "12h, 30d; 0 keeps them forever (the demo session is always kept)")
      ->envname("FLEXI_SESSION_TTL")
      ->capture_default_str();
  serve_cmd
      ->add_option("--snapshot-every", serve.snapshot_every,
                   "Snapshot a session (and compact its journal) every this many edits, so that a reload replays "
                   "at most that many; 0: not by count")
      ->envname("FLEXI_SNAPSHOT_EVERY")
      ->capture_default_str();
  serve_cmd
      ->add_option("--snapshot-tail-bytes", serve.snapshot_tail_bytes,
                   "... or once the edits journaled since the last snapshot hold this many bytes; 0: not by size")
      ->envname("FLEXI_SNAPSHOT_TAIL_BYTES")
      ->capture_default_str();
  serve_cmd
      ->add_option("--max-connections-per-address", serve.max_connections_per_address,
                   "Open connections from one client address (0 = unlimited; trusted proxies are exempt)")
      ->envname("FLEXI_MAX_CONNECTIONS_PER_ADDRESS")
      ->capture_default_str();
  serve_cmd
      ->add_option("--max-websockets-per-address", serve.max_websockets_per_address,
                   "Open WebSockets per client address (behind a trusted proxy: per X-Forwarded-For client)")
      ->envname("FLEXI_MAX_WEBSOCKETS_PER_ADDRESS")
      ->capture_default_str();
  serve_cmd
      ->add_option("--trust-proxy", serve.trusted_proxies,
                   "Address of a load balancer in front of the server (repeatable): not limited per address, and "
                   "its X-Forwarded-For names the client")
      ->envname("FLEXI_TRUST_PROXY")
      ->delimiter(',');
  serve_cmd
      ->add_option("--shutdown-delay", serve.shutdown_delay,
                   "Seconds between SIGTERM and the drain during which /readyz answers 503 (balancers move away)")
      ->envname("FLEXI_SHUTDOWN_DELAY")
      ->capture_default_str();
  serve_cmd
      ->add_option("--drain-timeout", serve.drain_timeout,
                   "Seconds the drain waits for in-flight answers, queued frames and close handshakes")
      ->envname("FLEXI_DRAIN_TIMEOUT")
      ->capture_default_str();
  serve_cmd
      ->add_option("--max-ws-queued-bytes", serve.max_ws_queued_bytes,
                   "Bytes all WebSocket outbound queues may hold together; past it the slowest reader is closed")
      ->envname("FLEXI_MAX_WS_QUEUED_BYTES")
      ->capture_default_str();

  std::string demo_dir, demo_scene = "cylinder";
  CLI::App* demo_cmd = app.add_subcommand("demo", "Write a generated demo case (mesh + constraints) to map");
  demo_cmd->add_option("--out", demo_dir, "Output directory")->required();
  demo_cmd
      ->add_option("--scene", demo_scene,
                   "cylinder: a tapered, bent cylinder (the tests' ground truth); mug: the server's demo, a printed "
                   "mug seen in perspective, with mask.png")
      ->check(CLI::IsMember({"cylinder", "mug"}))
      ->capture_default_str();

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return fail(e.what());
  }
  if (*tex_cmd && mask_opt->count() > 0) {
    // Each --mask belongs to the sticker given just before it on the command line.
    tex.masks.clear();
    const bool first = !tex.image.empty();
    // parse_order lists an option once per value taken: --sticker's two values are two entries.
    int entries = 0;
    for (const CLI::Option* o : tex_cmd->parse_order()) entries += o->get_name() == "--sticker";
    const int per_sticker = tex.stickers.size() >= 2 ? std::max(1, entries / int(tex.stickers.size() / 2)) : 1;
    int current = -1, sticker_entries = 0;
    size_t next_mask = 0;
    for (const CLI::Option* o : tex_cmd->parse_order()) {
      if (o->get_name() == "--image") current = 0;
      if (o->get_name() == "--sticker") current = (first ? 1 : 0) + sticker_entries++ / per_sticker;
      if (o != mask_opt) continue;
      if (current < 0) return fail("--mask must follow the --image or --sticker it masks");
      if (tex.masks.size() <= static_cast<size_t>(current)) tex.masks.resize(current + 1);
      if (!tex.masks[current].empty()) return fail("--mask: a sticker has two masks");
      tex.masks[current] = mask_values.at(next_mask++);
    }
  }
  try {
    if (*map_cmd) return runMap(map);
    if (*demo_cmd) return runDemo(demo_dir, demo_scene);
    if (*tex_cmd) return cli::runTexture(tex);
    if (*serve_cmd) return cli::runServe(serve);
  } catch (const std::exception& e) {
    // Only broken invariants throw; report them as one line rather than aborting.
    return fail(std::string("internal error: ") + e.what());
  }
  return 0;
}
