// The demo session (server/app/demo_session.h): its sticker carries a silhouette mask of the
// photographed mug, so that the painter never puts the photo's backdrop on the model's edges.
#include "server/app/demo_session.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <span>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/synthetic/mug_scene.h"
#include "core/synthetic/procedural_texture.h"
#include "server/store/sqlite_store.h"

namespace flexi::server {
namespace {

struct Dir {
  std::filesystem::path path;
  Dir() {
    path = std::filesystem::temp_directory_path() / ("flexi_demo_" + std::to_string(::getpid()) + "_" +
                                                     ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::create_directories(path);
  }
  ~Dir() { std::filesystem::remove_all(path); }
};

LinearImage decodeAsset(SessionManager& sessions, const std::string& id) {
  auto asset = sessions.store().getAsset(id);
  EXPECT_TRUE(asset.hasValue()) << asset.status().toString();
  if (!asset.hasValue()) return {};
  auto image = readImageFromMemory(
      std::span<const uint8_t>(reinterpret_cast<const uint8_t*>(asset->bytes.data()), asset->bytes.size()), id);
  EXPECT_TRUE(image.hasValue()) << image.status().toString();
  return image.hasValue() ? std::move(image).value() : LinearImage{};
}

// Painted atlas texels (alpha > 0) whose colour is within `tolerance` per sRGB channel of `colour`.
int64_t texelsNear(const Image8& atlas, const uint8_t* colour, int tolerance) {
  int64_t n = 0;
  for (size_t k = 0; k + 3 < atlas.rgba.size(); k += 4) {
    if (atlas.rgba[k + 3] == 0) continue;
    bool near = true;
    for (int c = 0; c < 3; ++c) near = near && std::abs(int(atlas.rgba[k + c]) - int(colour[c])) <= tolerance;
    n += near;
  }
  return n;
}

TEST(DemoSession, TheStickerHasASilhouetteMaskAndPaintsNoBackdrop) {
  Dir dir;
  auto store = openSqliteStore((dir.path / "store").string());
  ASSERT_TRUE(store.hasValue()) << store.status().toString();
  ManagerOptions o;
  o.texturing.atlas_size = 1024;  // the server's default (flexistickers serve --atlas-size)
  o.texturing.renderer.kind = render::RendererKind::kCpu;
  SessionManager sessions(std::move(store).value(), o);
  auto id = createDemoSession(sessions);
  ASSERT_TRUE(id.hasValue()) << id.status().toString();
  auto session = sessions.get(*id);
  ASSERT_TRUE(session.hasValue()) << session.status().toString();
  const SessionState state = (*session)->state();
  ASSERT_EQ(state.stickers.size(), 1u);
  const StickerSpec& sticker = state.stickers[0];
  EXPECT_EQ(sticker.name, "Mug photo");
  ASSERT_FALSE(sticker.mask.empty()) << "the demo sticker has no mask";

  const LinearImage photo = decodeAsset(sessions, sticker.image);
  const LinearImage mask = decodeAsset(sessions, sticker.mask);
  ASSERT_FALSE(photo.empty());
  ASSERT_EQ(mask.width, photo.width);
  ASSERT_EQ(mask.height, photo.height);
  // The photo stays opaque (the user sees the backdrop); the mask is opaque grey, white on the mug.
  const size_t n = static_cast<size_t>(photo.width) * photo.height;
  int64_t covered = 0, translucent_photo = 0, translucent_mask = 0;
  for (size_t k = 0; k < n; ++k) {
    translucent_photo += photo.rgba[4 * k + 3] != 65535;
    translucent_mask += mask.rgba[4 * k + 3] != 65535;
    covered += mask.rgba[4 * k] > 32767;
  }
  EXPECT_EQ(translucent_photo, 0);
  EXPECT_EQ(translucent_mask, 0);
  const double share = double(covered) / double(n);
  EXPECT_GT(share, 0.10);
  EXPECT_LT(share, 0.80);
  // Its corner is backdrop, not mug: black in the mask.
  EXPECT_EQ(mask.rgba[0], 0);

  // The backdrop's colour as the photo stores it (its top-left pixel is background).
  const Image8 photo8 = toImage8(photo);
  const uint8_t* backdrop = photo8.pixel(0, 0);
  auto frame = (*session)->renderNow();
  ASSERT_TRUE(frame.hasValue()) << frame.status().toString();
  ASSERT_GT(frame->frame.painted_texels, 0);
  // Measured on the 1024² atlas (CPU renderer): without the mask 40104 painted texels lie within
  // 4 levels per channel of the backdrop (the model's edges that the straight-vs-flared mapping
  // puts outside the photographed mug), with the mask 0 (erosion 1 or 2 alike). The tolerance of
  // 4 levels keeps the print's light blue dots, (171, 198, 199): 8 levels away, out of the count;
  // the bound of 100 leaves room for rounding in another renderer and is far below 40104.
  const int64_t with_mask = texelsNear(frame->frame.atlas, backdrop, 4);
  EXPECT_LT(with_mask, 100) << "backdrop-coloured texels painted with the mask";

  // Control: the same sticker without its mask paints the backdrop on many texels, so that the
  // bound above does detect a missing (or ineffective) mask.
  ASSERT_TRUE((*session)->edit({{"op", "update_sticker"}, {"sticker", sticker.id}, {"mask", nullptr}}).hasValue());
  auto unmasked = (*session)->renderNow();
  ASSERT_TRUE(unmasked.hasValue()) << unmasked.status().toString();
  const int64_t without_mask = texelsNear(unmasked->frame.atlas, backdrop, 4);
  EXPECT_EQ(unmasked->revision, frame->revision + 1);  // the state it painted: the edit's
  EXPECT_GT(without_mask, 10000) << "the unmasked demo no longer paints the backdrop: recheck the bound";
  EXPECT_GT(without_mask, 100 * std::max<int64_t>(with_mask, 1));
}

TEST(DemoSession, TheSilhouetteMaskKeepsOnlyPixelsFarFromTheRim) {
  const MugSceneOptions options;
  const PhotoScene scene = makeMugScene(options);
  const MipPyramid texture = MipPyramid::build(makeMugTexture(mugTextureOptions(options)));
  auto photo = SyntheticPhoto::render(scene.object, scene.model.uvs, scene.model.face_uvs, texture, scene.camera,
                                      mugPhotoRenderOptions(scene));
  ASSERT_TRUE(photo.hasValue()) << photo.status().toString();
  const std::vector<float> coverage = photo->coverage();
  const int w = photo->width(), h = photo->height();
  ASSERT_EQ(coverage.size(), static_cast<size_t>(w) * h);
  // Coverage is each pixel's share of covered samples: it sums to coveredSamples / s².
  double sum = 0;
  int64_t partial = 0;
  for (float c : coverage) {
    sum += c;
    partial += c > 0.0f && c < 1.0f;
  }
  const int s = photo->supersample();
  EXPECT_NEAR(sum * s * s, double(photo->coveredSamples()), 1e-3 * double(photo->coveredSamples()));
  EXPECT_GT(partial, 0) << "the silhouette is anti-aliased";

  for (int erode : {1, 2}) {
    const Image8 mask = demoSilhouetteMask(*photo, erode);
    ASSERT_EQ(mask.width, w);
    ASSERT_EQ(mask.height, h);
    int64_t white = 0, full = 0;
    for (int j = 0; j < h; ++j)
      for (int i = 0; i < w; ++i) {
        const uint8_t* p = mask.pixel(i, j);
        ASSERT_EQ(p[3], 255);
        ASSERT_TRUE(p[0] == 0 || p[0] == 255);
        full += coverage[static_cast<size_t>(j) * w + i] >= 1.0f;
        if (p[0] == 0) continue;
        ++white;
        // Every pixel within `erode` of a white one is fully covered: no rim pixel is painted.
        for (int b = -erode; b <= erode; ++b)
          for (int a = -erode; a <= erode; ++a) {
            const int x = i + a, y = j + b;
            ASSERT_TRUE(x >= 0 && x < w && y >= 0 && y < h) << i << ", " << j;
            ASSERT_GE(coverage[static_cast<size_t>(y) * w + x], 1.0f) << i << ", " << j << " erode " << erode;
          }
      }
    // The erosion takes a thin band only: most of the mug stays.
    EXPECT_GT(white, full * 9 / 10) << "erode " << erode;
    EXPECT_LT(white, full);
  }
}

}  // namespace
}  // namespace flexi::server
