// End-to-end tests of `flexistickers texture`: real files, real process, exit codes; the GLB is
// read back by the engine's own reader and the atlas PNG by the image module.

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/mesh_reader.h"
#include "core/texturing/texturing_engine.h"
#include "protocol/constraints_json.h"
#include "tests/cli/cli_test_util.h"

namespace {

namespace fs = std::filesystem;
using namespace flexi;

using flexi::cli_test::CliRun;
CliRun run(const std::string& args) { return flexi::cli_test::runCli(args); }

class TextureCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("flexi_tex_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    ASSERT_EQ(run("demo --out " + dir_.string()).exit_code, 0);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string path(const std::string& name) const { return (dir_ / name).string(); }
  std::string base() const {
    return "texture --mesh " + path("model.obj") + " --image " + path("photo.png") + " --constraints " +
           path("constraints.json") + " --renderer cpu --atlas-size 256";
  }
  fs::path dir_;
};

TEST_F(TextureCli, WritesAGlbTheReaderLoadsAndAnAtlasWithCoverage) {
  const CliRun r = run(base() + " --out " + path("model.glb") + " --atlas-out " + path("atlas.png"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("renderer: cpu"), std::string::npos) << r.stderr_text;
  auto glb = readMesh(path("model.glb"));
  ASSERT_TRUE(glb.hasValue()) << glb.status().toString();
  auto obj = readMesh(path("model.obj"));
  ASSERT_TRUE(obj.hasValue());
  EXPECT_EQ(glb->numFaces(), obj->numFaces());
  EXPECT_TRUE(glb->hasUVs());
  auto atlas = readImage(path("atlas.png"));
  ASSERT_TRUE(atlas.hasValue()) << atlas.status().toString();
  EXPECT_EQ(atlas->width, 256);
  int64_t covered = 0, total = int64_t{256} * 256;
  for (int64_t k = 0; k < total; ++k) covered += atlas->rgba[4 * k + 3] > 0;
  // The photo shows one side of the object: some but far from all of the atlas is painted.
  EXPECT_GT(covered, total / 20);
  EXPECT_LT(covered, total * 9 / 10);
}

// One pipeline: the command paints exactly what the engine's one-shot paints with its default
// options (the same atlas, mode, D-Buffer and culling defaults; POST /v1/texture is held to the
// same in ServerE2E.TextureRoutePaintsWhatTheEnginePaints).
TEST_F(TextureCli, PaintsWhatTheEnginesOneShotPaints) {
  const CliRun r = run(base() + " --out " + path("model.glb") + " --atlas-out " + path("atlas.png"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  auto mesh = readMesh(path("model.obj"));
  ASSERT_TRUE(mesh.hasValue());
  auto set = protocol::readConstraintSet(path("constraints.json"));
  ASSERT_TRUE(set.hasValue());
  StickerSpec sticker{.id = "s1", .image = path("photo.png")};
  sticker.mode = set->mode.value_or(kDefaultMappingMode);
  for (const Constraint& c : set->constraints) sticker.constraints.push_back({"c", c});
  auto files = [](const std::string& file) -> Expected<std::string> {
    std::ifstream in(file, std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    return bytes.str();
  };
  TexturingOptions options;
  options.atlas_size = 256;
  options.renderer.kind = render::RendererKind::kCpu;
  auto model = paintModel(std::move(mesh).value(), {&sticker, 1}, files, options);
  ASSERT_TRUE(model.hasValue()) << model.status().toString();
  ASSERT_TRUE(model->frame.stickers[0].painted) << model->frame.stickers[0].problem;
  // Byte for byte: the PNG the command wrote is the engine's atlas encoded (decoding would fold
  // the colour of uncovered texels into premultiplied zeros).
  auto png = encodeImage(model->frame.atlas);
  ASSERT_TRUE(png.hasValue());
  std::ifstream written(path("atlas.png"), std::ios::binary);
  const std::string written_bytes((std::istreambuf_iterator<char>(written)), std::istreambuf_iterator<char>());
  EXPECT_EQ(written_bytes, std::string(png->begin(), png->end()));
  // A different default on either side shows: the CLI without local culling paints otherwise.
  ASSERT_EQ(run(base() + " --no-local-cull --out " + path("b.glb") + " --atlas-out " + path("b.png")).exit_code, 0);
  std::ifstream other(path("b.png"), std::ios::binary);
  EXPECT_NE(std::string((std::istreambuf_iterator<char>(other)), std::istreambuf_iterator<char>()),
            std::string(png->begin(), png->end()));
}

TEST_F(TextureCli, NoDBufferPaintsMore) {
  // The paper's D-Buffer on its own (local culling off in both runs).
  ASSERT_EQ(run(base() + " --no-local-cull --out " + path("a.glb") + " --atlas-out " + path("on.png")).exit_code, 0);
  ASSERT_EQ(run(base() + " --no-local-cull --no-dbuffer --out " + path("b.glb") + " --atlas-out " + path("off.png"))
                .exit_code,
            0);
  auto on = readImage(path("on.png")), off = readImage(path("off.png"));
  ASSERT_TRUE(on.hasValue() && off.hasValue());
  int64_t n_on = 0, n_off = 0;
  for (size_t k = 3; k < on->rgba.size(); k += 4) {
    n_on += on->rgba[k] > 0;
    n_off += off->rgba[k] > 0;
  }
  EXPECT_GT(n_off, n_on * 3 / 2);  // the back of the cylinder maps into the photo too
}

int64_t paintedTexels(const Image8& atlas) {
  int64_t n = 0;
  for (size_t k = 3; k < atlas.rgba.size(); k += 4) n += atlas.rgba[k] > 0;
  return n;
}

TEST_F(TextureCli, LocalCullingAndMasksChangeWhatIsPainted) {
  // The demo photo without D-Buffer: culling by the local cameras alone still keeps the back off;
  // --no-local-cull paints it. A mask that is black on the left half leaves that half unpainted.
  ASSERT_EQ(run(base() + " --no-dbuffer --out " + path("a.glb") + " --atlas-out " + path("cull.png")).exit_code, 0);
  ASSERT_EQ(run(base() + " --no-dbuffer --no-local-cull --out " + path("b.glb") + " --atlas-out " + path("all.png"))
                .exit_code,
            0);
  auto photo = readImage(path("photo.png"));
  ASSERT_TRUE(photo.hasValue());
  Image8 mask;
  mask.width = photo->width;
  mask.height = photo->height;
  mask.rgba.assign(static_cast<size_t>(mask.width) * mask.height * 4, 255);
  for (int j = 0; j < mask.height; ++j)
    for (int i = 0; i < mask.width / 2; ++i)
      for (int c = 0; c < 3; ++c) mask.rgba[4 * (static_cast<size_t>(j) * mask.width + i) + c] = 0;
  ASSERT_TRUE(writeImage(mask, path("mask.png")).isOk());
  const CliRun m =
      run(base() + " --mask " + path("mask.png") + " --out " + path("c.glb") + " --atlas-out " + path("masked.png"));
  ASSERT_EQ(m.exit_code, 0) << m.stderr_text;
  ASSERT_EQ(run(base() + " --out " + path("d.glb") + " --atlas-out " + path("plain.png")).exit_code, 0);
  auto cull = readImage(path("cull.png")), all = readImage(path("all.png"));
  auto masked = readImage(path("masked.png")), plain = readImage(path("plain.png"));
  ASSERT_TRUE(cull.hasValue() && all.hasValue() && masked.hasValue() && plain.hasValue());
  const int64_t n_cull = paintedTexels(toImage8(*cull)), n_all = paintedTexels(toImage8(*all));
  const int64_t n_masked = paintedTexels(toImage8(*masked)), n_plain = paintedTexels(toImage8(*plain));
  EXPECT_GT(n_all, n_cull * 3 / 2) << n_cull << " " << n_all;
  EXPECT_LT(n_masked, n_plain * 4 / 5) << n_masked << " " << n_plain;
  EXPECT_GT(n_masked, n_plain / 5) << n_masked << " " << n_plain;
  // A mask for the second sticker, given after its --sticker, is accepted.
  const CliRun two = run(base() + " --sticker " + path("photo.png") + " " + path("constraints.json") + " --mask " +
                         path("mask.png") + " --out " + path("e.glb"));
  EXPECT_EQ(two.exit_code, 0) << two.stderr_text;
}

// The JSON chunk of a GLB file (empty object when the layout is not a GLB's).
nlohmann::json glbJson(const std::string& path, std::string* bin = nullptr) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  const std::string glb = ss.str();
  auto u32 = [&](size_t at) {
    uint32_t v = 0;
    for (int k = 3; k >= 0; --k) v = (v << 8) | static_cast<uint8_t>(glb[at + k]);
    return v;
  };
  if (glb.size() < 28 || glb.compare(0, 4, "glTF") != 0 || u32(16) != 0x4E4F534Au) return nlohmann::json::object();
  const uint32_t json_length = u32(12);
  if (20 + json_length + 8 > glb.size()) return nlohmann::json::object();
  if (bin) *bin = glb.substr(20 + json_length + 8);
  return nlohmann::json::parse(glb.substr(20, json_length), nullptr, false);
}

// Two different stickers on the same constraints: the demo photo kept on its left half (mask),
// a plain green photo kept on its right half. The atlas shows both, so output that paints only
// one sticker fails; the OBJ carries that atlas as its PNG, the Draco GLB as its JPEG.
TEST_F(TextureCli, TwoStickersObjOutputAndDraco) {
  auto photo = readImage(path("photo.png"));
  ASSERT_TRUE(photo.hasValue());
  const int w = photo->width, h = photo->height;
  auto halfMask = [&](bool left) {
    Image8 m;
    m.width = w;
    m.height = h;
    m.rgba.assign(static_cast<size_t>(w) * h * 4, 255);
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i)
        if ((i < w / 2) != left)
          for (int c = 0; c < 3; ++c) m.rgba[4 * (static_cast<size_t>(j) * w + i) + c] = 0;
    return m;
  };
  Image8 green;
  green.width = w;
  green.height = h;
  green.rgba.resize(static_cast<size_t>(w) * h * 4);
  for (size_t k = 0; k < green.rgba.size(); k += 4) {
    green.rgba[k] = green.rgba[k + 2] = 0;
    green.rgba[k + 1] = green.rgba[k + 3] = 255;
  }
  ASSERT_TRUE(writeImage(halfMask(true), path("left.png")).isOk());
  ASSERT_TRUE(writeImage(halfMask(false), path("right.png")).isOk());
  ASSERT_TRUE(writeImage(green, path("green.png")).isOk());
  const std::string two = base() + " --mask " + path("left.png") + " --sticker " + path("green.png") + " " +
                          path("constraints.json") + " --mask " + path("right.png");
  auto isGreen = [](const uint8_t* t) { return t[3] == 255 && t[1] > 230 && t[0] < 30 && t[2] < 30; };

  // The demo photo alone, masked the same way: none of its texels are green.
  ASSERT_EQ(run(base() + " --mask " + path("left.png") + " --out " + path("one.glb") + " --atlas-out " +
                path("one.png"))
                .exit_code,
            0);
  auto one = readImage(path("one.png"));
  ASSERT_TRUE(one.hasValue());
  const Image8 one8 = toImage8(*one);
  int64_t one_painted = 0, one_green = 0;
  for (size_t k = 0; k < one8.rgba.size(); k += 4) {
    one_painted += one8.rgba[k + 3] > 0;
    one_green += isGreen(&one8.rgba[k]);
  }
  EXPECT_EQ(one_green, 0);

  // OBJ with both stickers (affine).
  const CliRun r = run(two + " --mode affine --out " + path("out.obj"));
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("sticker " + path("photo.png") + ": "), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("sticker " + path("green.png") + ": "), std::string::npos) << r.stderr_text;
  EXPECT_TRUE(fs::exists(path("out.mtl")));
  auto obj = readMesh(path("out.obj"));
  ASSERT_TRUE(obj.hasValue()) << obj.status().toString();
  EXPECT_FALSE(obj->texture_path.empty());
  EXPECT_EQ(fs::path(obj->texture_path).filename(), "out.png");
  auto atlas = readImage(path("out.png"));
  ASSERT_TRUE(atlas.hasValue()) << atlas.status().toString();
  const Image8 a8 = toImage8(*atlas);
  int64_t painted = 0, green_texels = 0, other = 0;
  for (size_t k = 0; k < a8.rgba.size(); k += 4) {
    if (a8.rgba[k + 3] == 0) continue;
    ++painted;
    (isGreen(&a8.rgba[k]) ? green_texels : other) += 1;
  }
  std::printf("[ two stickers ] painted %lld texels: %lld green (the second sticker), %lld other; "
              "the first alone %lld\n",
              static_cast<long long>(painted), static_cast<long long>(green_texels), static_cast<long long>(other),
              static_cast<long long>(one_painted));
  EXPECT_GT(green_texels, painted / 5) << "the second sticker is not in the atlas";
  EXPECT_GT(other, painted / 5) << "the first sticker is not in the atlas";
  EXPECT_GT(painted, one_painted * 5 / 4) << "two half-masked stickers paint more than one";

  // Draco GLB with a JPEG atlas: the extension is required, the image is a JPEG.
  const CliRun d = run(two + " --draco --texture-format jpeg --out " + path("d.glb"));
  ASSERT_EQ(d.exit_code, 0) << d.stderr_text;
  auto glb = readMesh(path("d.glb"));
  ASSERT_TRUE(glb.hasValue()) << glb.status().toString();
  EXPECT_EQ(glb->numFaces(), obj->numFaces());
  std::string bin;
  const nlohmann::json gltf = glbJson(path("d.glb"), &bin);
  ASSERT_TRUE(gltf.is_object() && gltf.contains("asset")) << "d.glb is not a GLB";
  const nlohmann::json required = gltf.value("extensionsRequired", nlohmann::json::array());
  EXPECT_TRUE(std::find(required.begin(), required.end(), "KHR_draco_mesh_compression") != required.end())
      << "extensionsRequired: " << required.dump();
  ASSERT_EQ(gltf["images"].size(), 1u) << gltf.dump().substr(0, 400);
  EXPECT_EQ(gltf["images"][0].value("mimeType", ""), "image/jpeg");
  const nlohmann::json& view = gltf["bufferViews"][gltf["images"][0]["bufferView"].get<size_t>()];
  const size_t offset = view.value("byteOffset", size_t{0});
  ASSERT_LE(offset + 3, bin.size());
  EXPECT_EQ(bin.substr(offset, 3), "\xFF\xD8\xFF");
}

TEST_F(TextureCli, BadInputEndsWithOneLineAndExitCode1) {
  { std::ofstream(path("broken.png"), std::ios::binary) << "\x89PNG\r\n\x1a\n truncated"; }
  const std::string mesh = " --mesh " + path("model.obj");
  const std::string c = " --constraints " + path("constraints.json");
  const std::string out = " --out " + path("x.glb");
  const std::pair<std::string, std::string> cases[] = {
      {"texture" + mesh + " --image " + path("broken.png") + c + out, "broken.png"},
      {"texture" + mesh + " --image " + path("missing.png") + c + out, "missing.png"},
      {"texture" + mesh + " --image " + path("photo.png") + c + out + " --renderer vulkan", "--renderer"},
      {"texture" + mesh + " --image " + path("photo.png") + c + out + " --atlas-size 100", "--atlas-size"},
      {"texture" + mesh + " --image " + path("photo.png") + c + " --out " + path("x.fbx"), "--out"},
      {"texture" + mesh + " --image " + path("photo.png") + c + out + " --max-image-pixels 1000", "1000"},
      {"texture" + mesh + out, "no sticker"},
      {"texture" + mesh + " --image " + path("photo.png") + c + out + " --cull-cos 1.5", "--cull-cos"},
      {"texture" + mesh + " --mask " + path("photo.png") + " --image " + path("photo.png") + c + out,
       "--mask must follow"},
      {"texture" + mesh + " --image " + path("photo.png") + c + " --mask " + path("small.png") + out,
       "must be the same size"},
      {"texture" + mesh + " --image " + path("photo.png") + c + " --mask " + path("missing_mask.png") + out,
       "missing_mask.png"},
  };
  {
    Image8 small;
    small.width = small.height = 8;
    small.rgba.assign(256, 255);
    ASSERT_TRUE(writeImage(small, path("small.png")).isOk());
  }
  for (const auto& [args, needle] : cases) {
    const CliRun r = run(args);
    EXPECT_EQ(r.exit_code, 1) << args;
    EXPECT_NE(r.stderr_text.find("flexistickers: error: "), std::string::npos) << r.stderr_text;
    EXPECT_NE(r.stderr_text.find(needle), std::string::npos) << "expected '" << needle << "' in: " << r.stderr_text;
    // Our message is the last line and the only one, except that OpenImageIO 2.4's PNG reader
    // lets libpng print its own "libpng error: ..." line first for a truncated PNG.
    int lines = 0;
    for (char ch : r.stderr_text) lines += ch == '\n';
    const size_t last = r.stderr_text.rfind("flexistickers: error: ");
    EXPECT_EQ(r.stderr_text.find('\n', last), r.stderr_text.size() - 1) << r.stderr_text;
    EXPECT_LE(lines, r.stderr_text.find("libpng error") != std::string::npos ? 2 : 1) << r.stderr_text;
  }
}

// `demo --scene mug`: the server's demo case (a printed mug in perspective) with its silhouette
// mask; painted with the mask, (almost) no atlas texel has the photo's backdrop colour, without it
// many do (the flared photographed mug is wider than the straight model).
TEST(TextureCliMug, TheMugDemoCaseWithItsMaskPaintsNoBackdrop) {
  const fs::path dir = fs::temp_directory_path() / ("flexi_tex_mug_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  auto p = [&](const char* name) { return (dir / name).string(); };
  const CliRun demo = run("demo --scene mug --out " + dir.string());
  ASSERT_EQ(demo.exit_code, 0) << demo.stderr_text;
  EXPECT_NE(demo.stderr_text.find("25856-face mug and 8 constraints"), std::string::npos) << demo.stderr_text;
  for (const char* f : {"model.obj", "constraints.json", "photo.png", "mask.png"})
    EXPECT_TRUE(fs::exists(dir / f)) << f;
  auto photo = readImage(p("photo.png")), mask = readImage(p("mask.png"));
  ASSERT_TRUE(photo.hasValue() && mask.hasValue());
  EXPECT_EQ(mask->width, photo->width);
  EXPECT_EQ(mask->height, photo->height);
  const std::string base = "texture --mesh " + p("model.obj") + " --image " + p("photo.png") + " --constraints " +
                           p("constraints.json") + " --renderer cpu --atlas-size 256";
  const CliRun masked = run(base + " --mask " + p("mask.png") + " --out " + p("a.glb") + " --atlas-out " + p("a.png"));
  ASSERT_EQ(masked.exit_code, 0) << masked.stderr_text;
  EXPECT_NE(masked.stderr_text.find("8 constraints, mode affine"), std::string::npos) << masked.stderr_text;
  ASSERT_EQ(run(base + " --out " + p("b.glb") + " --atlas-out " + p("b.png")).exit_code, 0);
  const Image8 backdrop_photo = toImage8(*photo);
  const uint8_t* bg = backdrop_photo.pixel(0, 0);  // the corner is backdrop
  auto backdropTexels = [&](const char* file) {
    auto atlas = readImage(p(file));
    EXPECT_TRUE(atlas.hasValue());
    const Image8 a = toImage8(*atlas);
    int64_t n = 0;
    for (int j = 0; j < a.height; ++j)
      for (int i = 0; i < a.width; ++i) {
        const uint8_t* t = a.pixel(i, j);
        bool near = t[3] == 255;
        for (int c = 0; c < 3; ++c) near = near && std::abs(int(t[c]) - int(bg[c])) <= 4;
        n += near;
      }
    return n;
  };
  const int64_t with_mask = backdropTexels("a.png"), without = backdropTexels("b.png");
  std::printf("[ mug demo ] backdrop-coloured texels (256^2 atlas): %lld with the mask, %lld without\n",
              static_cast<long long>(with_mask), static_cast<long long>(without));
  EXPECT_LT(with_mask, 20);
  EXPECT_GT(without, 500);
  // An unknown scene is refused with a message.
  const CliRun bad = run("demo --scene cube --out " + dir.string());
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.stderr_text.find("cube not in"), std::string::npos) << bad.stderr_text;
  fs::remove_all(dir);
}

}  // namespace
