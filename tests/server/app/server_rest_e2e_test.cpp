// The REST API end to end over real sockets on 127.0.0.1 (server/app/api.h on the real transport):
// the flow from a mesh upload to an atlas, GLBs (plain and Draco), the mapping, edits with
// undo/redo; the GLBs through the Khronos glTF Validator and Debian's draco_decoder (tests of their
// own that skip without the tool; ctest's tools.installed fails then); then one case per kind of
// bad input, each answered with its status and an RFC 9457 body naming the problem, the session
// and the server unharmed afterwards.
#include <gtest/gtest.h>

#include "core/texturing/texturing_engine.h"
#include "tests/server/app/e2e_test_util.h"

namespace flexi::server::e2e {
namespace {

json sessionJson(std::uint16_t port, const std::string& id) {
  const HttpRes res = httpCall(port, http::verb::get, "/v1/sessions/" + id);
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  return jsonBody(res);
}

const json* findConstraint(const json& state, const std::string& sticker, const std::string& constraint) {
  for (const json& s : state["stickers"])
    if (s["id"] == sticker)
      for (const json& c : s["constraints"])
        if (c["id"] == constraint) return &c;
  return nullptr;
}

// GET model.glb and model.glb?draco=1 of a session, both checked to be GLBs.
struct ModelGlbs {
  std::string plain, draco;
  GlbChunks plain_chunks, draco_chunks;
};
void getModelGlbs(std::uint16_t port, const std::string& id, ModelGlbs* out) {
  const std::string base = "/v1/sessions/" + id;
  HttpRes res = httpCall(port, http::verb::get, base + "/model.glb");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(res[http::field::content_type], "model/gltf-binary");
  out->plain = res.body();
  res = httpCall(port, http::verb::get, base + "/model.glb?draco=1");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  out->draco = res.body();
  out->plain_chunks = parseGlb(out->plain);
  out->draco_chunks = parseGlb(out->draco);
  ASSERT_TRUE(out->plain_chunks.gltf.is_object()) << "model.glb is not a GLB";
  ASSERT_TRUE(out->draco_chunks.gltf.is_object()) << "model.glb?draco=1 is not a GLB";
}

TEST(ServerE2E, RestFlowFromUploadToGlb) {
  ServerFixture f;
  const std::uint16_t port = f.port();
  RestSession s;
  ASSERT_NO_FATAL_FAILURE(createRestSession(port, &s, 12));
  EXPECT_EQ(s.revision, 13u);
  const std::string base = "/v1/sessions/" + s.id;
  const SceneData& scene = sceneData();

  json described = sessionJson(port, s.id);
  EXPECT_EQ(described["revision"], 13);
  EXPECT_EQ(described["mesh"]["faces"], scene.scene.model.numFaces());
  EXPECT_EQ(described["mesh"]["vertices"], scene.scene.model.numVertices());
  EXPECT_EQ(described["atlas"]["width"], 256);
  ASSERT_EQ(described["state"]["stickers"].size(), 1u);
  EXPECT_EQ(described["state"]["stickers"][0]["constraints"].size(), 12u);

  // Atlas, PNG at full size: the photo covers a decent share of the texels.
  HttpRes res = httpCall(port, http::verb::get, base + "/atlas");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(res[http::field::content_type], "image/png");
  EXPECT_EQ(res["X-Revision"], "13");
  const LinearImage atlas = decodeImage(res.body(), "atlas.png");
  ASSERT_EQ(atlas.width, 256);
  ASSERT_EQ(atlas.height, 256);
  const double share = alphaShare(atlas);
  std::printf("[ e2e ] atlas 256x256: %.1f%% of the texels painted\n", 100 * share);
  EXPECT_GT(share, 0.10);

  // JPEG, resized.
  res = httpCall(port, http::verb::get, base + "/atlas?format=jpeg&size=128");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(res[http::field::content_type], "image/jpeg");
  ASSERT_GE(res.body().size(), 3u);
  EXPECT_EQ(res.body().substr(0, 3), "\xFF\xD8\xFF");
  const LinearImage small = decodeImage(res.body(), "atlas.jpg");
  EXPECT_EQ(small.width, 128);
  EXPECT_EQ(small.height, 128);

  // GLB, plain and Draco (the external validators check them in the tests below).
  ModelGlbs glbs;
  ASSERT_NO_FATAL_FAILURE(getModelGlbs(port, s.id, &glbs));
  EXPECT_FALSE(glbs.plain_chunks.gltf.contains("extensionsUsed") &&
               glbs.plain_chunks.gltf["extensionsUsed"].dump().find("KHR_draco") != std::string::npos);
  EXPECT_NE(
      glbs.draco_chunks.gltf.value("extensionsRequired", json::array()).dump().find("KHR_draco_mesh_compression"),
      std::string::npos);
  EXPECT_LT(glbs.draco.size(), glbs.plain.size());
  // The engine reads both back with the mesh's faces.
  for (const std::string* glb : {&glbs.plain, &glbs.draco}) {
    auto mesh = readMeshFromMemory(*glb, "glb");
    ASSERT_TRUE(mesh) << mesh.status().toString();
    EXPECT_EQ(mesh->numFaces(), scene.scene.model.numFaces());
  }
  EXPECT_EQ(dracoBuffer(glbs.draco_chunks).substr(0, 5), "DRACO");

  // Mapping: one T(v) per vertex.
  res = httpCall(port, http::verb::get, base + "/mapping?sticker=s1");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  const json mapping = jsonBody(res);
  ASSERT_TRUE(mapping.is_object()) << res.body().substr(0, 200);
  EXPECT_EQ(mapping["vertices"].size(), static_cast<size_t>(scene.scene.model.numVertices()));
  EXPECT_EQ(mapping["distanceSum"].size(), static_cast<size_t>(scene.scene.model.numVertices()));
  EXPECT_EQ(mapping["sticker"], "s1");
  EXPECT_EQ(mapping["revision"], 13);
  // A constrained vertex maps (close) to its image point.
  const Constraint& c0 = scene.scene.constraints[0];
  const json& t0 = mapping["vertices"][static_cast<size_t>(c0.mesh.vertex)];
  EXPECT_NEAR(t0[0].get<double>(), c0.image.x() / 2, 2.0);
  EXPECT_NEAR(t0[1].get<double>(), c0.image.y() / 2, 2.0);

  // PATCH moves a constraint; undo and redo are one revision each and swap the states.
  const std::string cid = s.constraints[3];
  const json before = sessionJson(port, s.id)["state"];
  const json* c = findConstraint(before, "s1", cid);
  ASSERT_NE(c, nullptr) << before.dump();
  const double x = (*c)["image"][0], y = (*c)["image"][1];
  res = httpCall(port, http::verb::patch, base + "/stickers/s1/constraints/" + cid,
                 json{{"image", {x + 7.5, y - 3.25}}}.dump());
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(jsonBody(res)["revision"], 14);
  const json moved = sessionJson(port, s.id);
  EXPECT_EQ(moved["revision"], 14);
  c = findConstraint(moved["state"], "s1", cid);
  ASSERT_NE(c, nullptr);
  EXPECT_DOUBLE_EQ((*c)["image"][0].get<double>(), x + 7.5);
  EXPECT_DOUBLE_EQ((*c)["image"][1].get<double>(), y - 3.25);
  EXPECT_EQ(moved["can_undo"], true);
  EXPECT_EQ(moved["can_redo"], false);

  res = httpCall(port, http::verb::post, base + "/undo");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(jsonBody(res)["revision"], 15);
  json now = sessionJson(port, s.id);
  EXPECT_EQ(now["revision"], 15);
  EXPECT_EQ(now["state"], before);
  EXPECT_EQ(now["can_redo"], true);
  res = httpCall(port, http::verb::post, base + "/redo");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(jsonBody(res)["revision"], 16);
  now = sessionJson(port, s.id);
  EXPECT_EQ(now["revision"], 16);
  EXPECT_EQ(now["state"], moved["state"]);
  // The same through POST /edits.
  res = httpCall(port, http::verb::post, base + "/edits", R"({"op": "undo"})");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(jsonBody(res)["revision"], 17);
  EXPECT_EQ(sessionJson(port, s.id)["state"], before);

  // Operations endpoints.
  res = httpCall(port, http::verb::get, "/healthz");
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  res = httpCall(port, http::verb::get, "/readyz");
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  res = httpCall(port, http::verb::get, "/metrics");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_NE(res.body().find("flexi_paint_seconds_bucket{le="), std::string::npos) << res.body();
  EXPECT_NE(res.body().find("flexi_http_requests_total"), std::string::npos);
  EXPECT_NE(res.body().find("flexi_open_connections"), std::string::npos) << "transport metrics missing";
  // Nobody watched over a WebSocket: the REST edits painted nothing in the background.
  EXPECT_NE(res.body().find("\nflexi_frames_total 0\n"), std::string::npos) << res.body();
  res = httpCall(port, http::verb::get, "/v1/openapi.json");
  if (std::filesystem::exists(ServerFixture::openapiPath())) {
    ASSERT_EQ(res.result_int(), 200u) << describe(res);
    const json doc = jsonBody(res);
    ASSERT_TRUE(doc.is_object()) << "openapi.json is not JSON";
    EXPECT_TRUE(doc.contains("openapi")) << "not an OpenAPI document";
  } else {
    EXPECT_TRUE(isProblem(res, 404, "OpenAPI"));
  }
}

// ---------------------------------------------------------------------------------------------
// Bad input

// What the web client reads besides the session: its stickers' photos and the demo's id.

// The session's GLBs, plain and Draco, pass the Khronos glTF Validator with no errors. Skips
// without node or the validator (ctest's tools.installed fails then).
// One pipeline: POST /v1/texture paints exactly what the engine's one-shot paints with the
// server's options (TextureCli.PaintsWhatTheEnginesOneShotPaints holds the CLI to the same).
TEST(ServerE2E, TextureRoutePaintsWhatTheEnginePaints) {
  ServerFixture f;
  const SceneData& scene = sceneData();
  json constraints = {{"constraints", json::array()}};
  for (int k = 0; k < 12; ++k) constraints["constraints"].push_back(constraintBody(k));
  auto part = [](const std::string& name, const std::string& filename, const std::string& body) {
    return "--B\r\nContent-Disposition: form-data; name=\"" + name + "\"" +
           (filename.empty() ? "" : "; filename=\"" + filename + "\"") + "\r\n\r\n" + body + "\r\n";
  };
  const std::string form = part("mesh", "scene.obj", scene.obj) + part("image", "photo.png", scene.photo) +
                           part("constraints", "", constraints.dump()) + "--B--\r\n";
  const HttpRes res = httpCall(f.port(), http::verb::post, "/v1/texture", form,
                               {{"Content-Type", "multipart/form-data; boundary=B"}});
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  const GlbChunks glb = parseGlb(res.body());
  ASSERT_TRUE(glb.gltf.is_object());
  const json& view = glb.gltf.at("bufferViews").at(glb.gltf.at("images").at(0).at("bufferView").get<size_t>());
  const std::string served = glb.bin.substr(view.value("byteOffset", size_t{0}), view.at("byteLength").get<size_t>());

  StickerSpec sticker{.id = "s1", .image = "photo"};
  for (int k = 0; k < 12; ++k) {
    Constraint c = scene.scene.constraints[static_cast<size_t>(k)];
    c.image /= 2;
    sticker.constraints.push_back({"c" + std::to_string(k + 1), c});
  }
  auto photo = [&](const std::string&) -> Expected<std::string> { return scene.photo; };
  auto mesh = readMeshFromMemory(scene.obj, "scene.obj");
  ASSERT_TRUE(mesh.hasValue());
  auto model = paintModel(std::move(mesh).value(), {&sticker, 1}, photo, f.manager().options().texturing);
  ASSERT_TRUE(model.hasValue()) << model.status().toString();
  // Byte for byte: the embedded PNG is the engine's atlas encoded (decoding would fold the colour
  // of uncovered texels into premultiplied zeros).
  auto png = encodeTexture(model->frame.atlas);
  ASSERT_TRUE(png.hasValue());
  EXPECT_EQ(served, std::string(png->bytes.begin(), png->bytes.end()));
  EXPECT_EQ(res["X-Painted-Texels"], std::to_string(model->frame.painted_texels));
}

TEST(ServerE2E, ModelGlbsPassTheKhronosGltfValidator) {
  if (const std::string missing = flexi::test::missingGltfValidator(); !missing.empty()) GTEST_SKIP() << missing;
  ServerFixture f;
  RestSession s;
  ASSERT_NO_FATAL_FAILURE(createRestSession(f.port(), &s, 12));
  ModelGlbs glbs;
  ASSERT_NO_FATAL_FAILURE(getModelGlbs(f.port(), s.id, &glbs));
  const TempDir dir("rest_glb");
  writeFile(dir.path() / "model.glb", glbs.plain);
  writeFile(dir.path() / "model_draco.glb", glbs.draco);
  std::string output;
  const json report = validateGltf({dir.path() / "model.glb", dir.path() / "model_draco.glb"}, &output);
  ASSERT_TRUE(report.is_object()) << "validator output is not JSON:\n" << output;
  ASSERT_EQ(report["files"].size(), 2u) << output;
  for (const json& file : report["files"]) {
    ASSERT_FALSE(file.contains("failure")) << file.dump(1);
    EXPECT_EQ(file["errors"], 0) << file["file"] << ": " << file["messages"].dump(1);
    std::printf("[ gltf-validator %s ] %s: %d errors, %d warnings\n", report.value("validator", "?").c_str(),
                std::filesystem::path(file["file"].get<std::string>()).filename().c_str(), file["errors"].get<int>(),
                file["warnings"].get<int>());
  }
}

// The Draco GLB's KHR_draco_mesh_compression buffer decodes with Debian's draco_decoder to the
// mesh's faces. Skips without draco_decoder (ctest's tools.installed fails then).
TEST(ServerE2E, DracoModelGlbDecodesWithDracoDecoder) {
  if (const std::string missing = flexi::test::missingDracoDecoder(); !missing.empty()) GTEST_SKIP() << missing;
  ServerFixture f;
  RestSession s;
  ASSERT_NO_FATAL_FAILURE(createRestSession(f.port(), &s, 12));
  ModelGlbs glbs;
  ASSERT_NO_FATAL_FAILURE(getModelGlbs(f.port(), s.id, &glbs));
  const std::string drc = dracoBuffer(glbs.draco_chunks);
  ASSERT_FALSE(drc.empty()) << "no KHR_draco_mesh_compression buffer in model.glb?draco=1";
  const TempDir dir("rest_drc");
  std::string output;
  EXPECT_EQ(dracoDecodedFaces(drc, dir.path(), &output), sceneData().scene.model.numFaces()) << output;
}
TEST(ServerE2E, StickerPhotosAndTheDemoSessionForTheWebClient) {
  {
    ServerFixture f;
    RestSession s;
    ASSERT_NO_FATAL_FAILURE(createRestSession(f.port(), &s, 3));
    const std::string base = "/v1/sessions/" + s.id;
    HttpRes res = httpCall(f.port(), http::verb::get, base + "/images/" + s.image);
    ASSERT_EQ(res.result_int(), 200u) << describe(res);
    EXPECT_EQ(res[http::field::content_type], "image/png");  // sniffed: the store keeps no type
    EXPECT_EQ(res.body(), sceneData().photo);                // the uploaded bytes
    EXPECT_NE(res[http::field::cache_control].find("immutable"), std::string::npos);
    // An asset no sticker of the session uses is not served, even when the store has it.
    const std::string other(64, 'a');
    res = httpCall(f.port(), http::verb::get, base + "/images/" + other);
    EXPECT_EQ(res.result_int(), 404u) << describe(res);
    EXPECT_NE(jsonBody(res)["detail"].get<std::string>().find(other), std::string::npos);
    auto mesh_asset = f.manager().get(s.id);
    ASSERT_TRUE(mesh_asset);
    res = httpCall(f.port(), http::verb::get,
                   base + "/images/" + (*mesh_asset)->describe()["mesh"]["asset"].get<std::string>());
    EXPECT_EQ(res.result_int(), 404u) << "the mesh is not a sticker photo: " << describe(res);
    res = httpCall(f.port(), http::verb::post, base + "/images/" + s.image);
    EXPECT_EQ(res.result_int(), 405u) << describe(res);
    // No demo configured.
    res = httpCall(f.port(), http::verb::get, "/v1/demo");
    EXPECT_EQ(res.result_int(), 404u) << describe(res);
  }
  FixtureOptions fo;
  fo.demo_session = "0123456789abcdef0123456789abcdef";
  ServerFixture f(fo);
  const HttpRes res = httpCall(f.port(), http::verb::get, "/v1/demo");
  ASSERT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_EQ(jsonBody(res)["session"], fo.demo_session);
}

class ServerBadInputE2E : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_NO_FATAL_FAILURE(createRestSession(f_.port(), &s_, 3));
    base_ = "/v1/sessions/" + s_.id;
  }
  // The server still answers, the session is where it was.
  void expectUnharmed() {
    const HttpRes res = httpCall(f_.port(), http::verb::get, base_);
    ASSERT_EQ(res.result_int(), 200u) << describe(res);
    EXPECT_EQ(jsonBody(res)["revision"], s_.revision);
    EXPECT_EQ(httpCall(f_.port(), http::verb::get, "/healthz").result_int(), 200u);
  }
  HttpRes post(const std::string& target, std::string body) {
    return httpCall(f_.port(), http::verb::post, target, std::move(body));
  }

  ServerFixture f_;
  RestSession s_;
  std::string base_;
};

TEST_F(ServerBadInputE2E, MalformedJsonEdit400) {
  EXPECT_TRUE(isProblem(post(base_ + "/edits", R"({"op": "add_constraint", "sticker": )"), 400, "not valid JSON"));
  EXPECT_TRUE(isProblem(post(base_ + "/edits", "[1, 2]"), 400, "JSON object"));
  EXPECT_TRUE(isProblem(post(base_ + "/stickers/s1/constraints", "{mesh: 1}"), 400, "JSON"));
  expectUnharmed();
}

TEST_F(ServerBadInputE2E, UnknownOp422) {
  EXPECT_TRUE(
      isProblem(post(base_ + "/edits", R"({"op": "teleport_sticker", "sticker": "s1"})"), 422, "teleport_sticker"));
  expectUnharmed();
}

TEST_F(ServerBadInputE2E, UnknownSticker422) {
  EXPECT_TRUE(isProblem(post(base_ + "/stickers/s77/constraints", constraintBody(0).dump()), 422, "s77"));
  EXPECT_TRUE(isProblem(
      httpCall(f_.port(), http::verb::patch, base_ + "/stickers/s1/constraints/c999", json{{"image", {1, 2}}}.dump()),
      422, "c999"));
  // The mapping of an unknown sticker is a missing resource.
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::get, base_ + "/mapping?sticker=s77"), 404, "s77"));
  expectUnharmed();
}

TEST_F(ServerBadInputE2E, VertexOutOfRange422) {
  const int vertices = sceneData().scene.model.numVertices();
  EXPECT_TRUE(isProblem(
      post(base_ + "/stickers/s1/constraints", json{{"mesh", {{"vertex", vertices}}}, {"image", {10, 10}}}.dump()), 422,
      "vertex"));
  EXPECT_TRUE(
      isProblem(post(base_ + "/stickers/s1/constraints", json{{"mesh", {{"vertex", -1}}}, {"image", {10, 10}}}.dump()),
                422, "vertex"));
  EXPECT_TRUE(isProblem(post(base_ + "/stickers/s1/constraints",
                             json{{"mesh", {{"face", 1 << 20}, {"bary", {0.2, 0.3, 0.5}}}}, {"image", {1, 1}}}.dump()),
                        422, "face"));
  expectUnharmed();
}

TEST_F(ServerBadInputE2E, UploadsThatAreNotMeshesOrImages) {
  const size_t sessions_before = f_.store().listSessions()->size();
  // Not a mesh (an OBJ-hinted text that is no OBJ, and bytes with no format at all).
  EXPECT_TRUE(isProblem(post("/v1/sessions?format=obj", "this is not a mesh\n\x01\x02\x03"), 400, "no faces"));
  // Bytes of no mesh format at all: unprocessable.
  EXPECT_TRUE(
      isProblem(post("/v1/sessions", std::string("\x89PNG\r\n\x1a\n garbage", 17)), 422, "unknown mesh format"));
  EXPECT_TRUE(isProblem(post("/v1/sessions?format=ply", "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n"),
                        400, ""));
  // Empty.
  EXPECT_TRUE(isProblem(post("/v1/sessions?format=obj", ""), 422, "empty"));
  EXPECT_EQ(f_.store().listSessions()->size(), sessions_before) << "a bad upload created a session";
  // Not an image; an empty image upload.
  for (const std::string& bytes : {std::string("this is plain text, not an image"),
                                   std::string("GIF89a but not really an image at all"),  // "claims" 25120 x 29813
                                   sceneData().photo.substr(0, sceneData().photo.size() / 2)}) {  // truncated PNG
    const HttpRes res = post(base_ + "/images", bytes);
    EXPECT_GE(res.result_int(), 400u);
    EXPECT_LT(res.result_int(), 500u) << describe(res);
    EXPECT_TRUE(isProblem(res, res.result_int(), "image")) << describe(res);
    std::printf("[ e2e ] not an image (%zu bytes): %s\n", bytes.size(), describe(res).c_str());
  }
  EXPECT_TRUE(isProblem(post(base_ + "/images", ""), 422, "empty"));
  expectUnharmed();
}

TEST_F(ServerBadInputE2E, UploadOverTheBodyLimit413) {
  // Header only: refused as soon as Content-Length is read, before any body arrives.
  {
    server::test::HttpClient client(f_.port());
    ASSERT_FALSE(client.connect_error);
    ASSERT_FALSE(client.writeRaw("POST /v1/sessions?format=obj HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: " +
                                 std::to_string(8ull * 1024 * 1024) + "\r\n\r\n"));
    HttpRes res;
    ASSERT_FALSE(client.read(res));
    EXPECT_TRUE(isProblem(res, 413, ""));
  }
  // A whole body one byte over the limit.
  std::string big(4ull * 1024 * 1024 + 1, 'v');
  EXPECT_TRUE(isProblem(post("/v1/sessions?format=obj", std::move(big)), 413, ""));
  EXPECT_GE(f_.server().metrics().rejected_413, 1u);
  expectUnharmed();
}

TEST_F(ServerBadInputE2E, UnknownSessionWrongMethodUnknownPath) {
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::get, "/v1/sessions/0123456789abcdef0123456789abcdef"), 404,
                        "0123456789abcdef0123456789abcdef"));
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::get, "/v1/sessions/not-an-id/atlas"), 404, "not-an-id"));
  EXPECT_TRUE(
      isProblem(post("/v1/sessions/0123456789abcdef0123456789abcdef/edits", R"({"op": "undo"})"), 404, "no session"));
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::delete_, "/v1/sessions"), 405, "method"));
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::put, base_ + "/atlas"), 405, "method"));
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::get, base_ + "/undo"), 405, "method"));
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::get, base_ + "/nothing-here"), 404, "nothing-here"));
  // A query parameter out of range.
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::get, base_ + "/atlas?size=100000"), 400, "size"));
  EXPECT_TRUE(isProblem(httpCall(f_.port(), http::verb::get, base_ + "/atlas?format=gif"), 400, "format"));
  // Undo with nothing to redo is a conflict.
  EXPECT_TRUE(isProblem(post(base_ + "/redo", ""), 409, "nothing to redo"));
  expectUnharmed();
}

TEST_F(ServerBadInputE2E, TruncatedUploadsDoNotHurtTheServer) {
  const size_t sessions_before = f_.store().listSessions()->size();
  const std::string obj = sceneData().obj;
  // The client promises the whole mesh, sends a tenth of it and hangs up.
  {
    server::test::HttpClient client(f_.port());
    ASSERT_FALSE(client.connect_error);
    ASSERT_FALSE(client.writeRaw("POST /v1/sessions?format=obj HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: " +
                                 std::to_string(obj.size()) + "\r\n\r\n" + obj.substr(0, obj.size() / 10)));
    boost::system::error_code ec;
    client.stream.socket().shutdown(tcp::socket::shutdown_both, ec);
    client.stream.socket().close(ec);
  }
  EXPECT_EQ(httpCall(f_.port(), http::verb::get, "/healthz").result_int(), 200u);
  // The same, but the client stays and goes quiet: 408 after body_timeout (1 s here).
  {
    server::test::HttpClient client(f_.port());
    ASSERT_FALSE(client.connect_error);
    ASSERT_FALSE(client.writeRaw("POST " + base_ +
                                 "/images HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 100000\r\n\r\n" +
                                 sceneData().photo.substr(0, 1000)));
    HttpRes res;
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_FALSE(client.read(res));
    EXPECT_TRUE(isProblem(res, 408, ""));
    EXPECT_LT(std::chrono::steady_clock::now() - t0, 4s);
  }
  // Garbage instead of HTTP.
  {
    server::test::HttpClient client(f_.port());
    ASSERT_FALSE(client.connect_error);
    ASSERT_FALSE(client.writeRaw("\x16\x03\x01 this is TLS, or noise\r\n\r\n"));
    // The transport answers a request it cannot parse with one 400 problem, then closes.
    HttpRes res;
    const auto ec = client.read(res);
    ASSERT_FALSE(ec) << "no answer to a malformed request: " << ec.message();
    EXPECT_TRUE(isProblem(res, 400, "malformed HTTP request")) << describe(res);
    EXPECT_FALSE(res.keep_alive());
    EXPECT_TRUE(client.closedByServer());
  }
  EXPECT_EQ(f_.store().listSessions()->size(), sessions_before) << "a truncated upload created a session";
  expectUnharmed();
  // And a complete upload still works.
  EXPECT_EQ(post("/v1/sessions?format=obj", obj).result_int(), 201u);
}

TEST(ServerE2E, BearerTokenProtectsTheApi) {
  FixtureOptions fo;
  fo.bearer_token = "s3cret-t0ken";
  ServerFixture f(fo);
  const Headers right = {{"Authorization", "Bearer s3cret-t0ken"}};
  HttpRes res = httpCall(f.port(), http::verb::post, "/v1/sessions?format=obj", sceneData().obj);
  EXPECT_TRUE(isProblem(res, 401, "bearer token"));
  EXPECT_EQ(res[http::field::www_authenticate], "Bearer");
  EXPECT_TRUE(isProblem(httpCall(f.port(), http::verb::post, "/v1/sessions?format=obj", sceneData().obj,
                                 {{"Authorization", "Bearer wrong"}}),
                        401, "bearer token"));
  EXPECT_TRUE(isProblem(httpCall(f.port(), http::verb::post, "/v1/sessions?format=obj", sceneData().obj,
                                 {{"Authorization", "s3cret-t0ken"}}),
                        401, "bearer token"));
  EXPECT_EQ(f.store().listSessions()->size(), 0u) << "an unauthorised upload created a session";
  res = httpCall(f.port(), http::verb::post, "/v1/sessions?format=obj", sceneData().obj, right);
  ASSERT_EQ(res.result_int(), 201u) << describe(res);
  const std::string id = jsonBody(res)["id"];
  res = httpCall(f.port(), http::verb::get, "/v1/sessions/" + id, {}, right);
  EXPECT_EQ(res.result_int(), 200u) << describe(res);
  EXPECT_TRUE(isProblem(httpCall(f.port(), http::verb::get, "/v1/sessions/" + id), 401, "bearer token"));
  // Health probes stay open (load balancers carry no token).
  EXPECT_EQ(httpCall(f.port(), http::verb::get, "/healthz").result_int(), 200u);
}

}  // namespace
}  // namespace flexi::server::e2e
