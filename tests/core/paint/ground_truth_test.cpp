// Ground truth for painting (issue 3 "Proof"): the model cylinder of makePhotoScene carries a known
// procedural texture in its own UV layout; a synthetic photo of the photographed object (tapered,
// bent, same vertex order, carrying the same texture) is rendered with a true z-buffer; the atlas
// is painted back from that photo with the mapping recovered from the scene's 12 constraints, on
// the CPU renderer. Because the atlas is the model's own UV layout at the texture's size, atlas
// texel (i, j) should come out as texture texel (i, j), and every texel's surface point is either
// truly visible in the photo or not. Measured per mode:
//   - PSNR of the painted texels against the known texture, in sRGB 8-bit (what a viewer shows;
//     the atlas is sRGB8 and the texture is converted with linearToSrgb + quantize8), RGB only:
//     over all painted texels, over those also truly visible, and over the "resolved" ones among
//     those: where the photo has at least one pixel per texel in every direction (the smaller
//     singular value of the true atlas → photo Jacobian >= 1). Near the silhouettes the photo
//     squeezes many texels into a pixel and no mapping could bring their detail back, so the
//     resolved PSNR is the one that measures registration;
//   - coverage precision (painted texels that are truly visible) and recall (truly visible texels
//     that are painted), with and without the D-Buffer.
// The identity check: object = model under a far, long-focal camera (weak perspective, the paper's
// assumption) must give a high PSNR, which a half-pixel offset or a v flip anywhere in the chain
// (photo renderer, mapping, layer geometry, renderer, sampler) would destroy.

#include <gtest/gtest.h>

#include <Eigen/LU>
#include <Eigen/SVD>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>
#include <string>

#include "core/atlas/atlas.h"
#include "core/image/image_convert.h"
#include "core/image/mip_pyramid.h"
#include "core/mapping/mapping_solver.h"
#include "core/paint/atlas_painter.h"
#include "core/render/cpu/cpu_renderer.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"

namespace flexi {
namespace {

// Atlas = texture size. 1024 x 512 keeps texels about square on the model (circumference 2π
// against height 3), so the renderer's isotropic level of detail blurs neither axis for the other.
constexpr int kAtlasW = 1024, kAtlasH = 512;

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::vector<uint8_t> toSrgb8(const LinearImage& t) {
  std::vector<uint8_t> out(static_cast<size_t>(t.width) * t.height * 3);
  for (size_t k = 0; k < out.size() / 3; ++k)
    for (int c = 0; c < 3; ++c) out[3 * k + c] = quantize8(linearToSrgb(t.rgba[4 * k + c] / 65535.0f));
  return out;
}

// Everything one scene's measurements need, built once per test.
struct Bench {
  PhotoScene scene;
  LinearImage texture;            // in the model's own UV layout, kAtlasW x kAtlasH
  std::vector<uint8_t> texture8;  // sRGB8 RGB of the texture
  // The atlas painted: the model's own layout (then reference8 = texture8) or a generated one.
  int atlas_w = 0, atlas_h = 0;
  TexCoords atlas_uvs;
  Triangles atlas_face_uvs;
  std::vector<uint8_t> reference8;  // per atlas texel: sRGB8 RGB the painting should produce
  std::optional<SyntheticPhoto> photo;
  MipPyramid pyramid;  // of the photo: the sticker's image
  TexelSurfacePoints texels;
  std::vector<uint8_t> truly_visible;  // per texel: its surface point is visible in the photo
  std::vector<uint8_t> resolved;       // per texel: >= 1 photo pixel per texel in every direction
  std::optional<MappingSolver> solver;
};

/// `generated`: paint into this atlas (from core/atlas) instead of the model's own layout.
Bench makeBench(const PhotoSceneOptions& options, const Atlas* generated = nullptr) {
  Bench b;
  b.scene = makePhotoScene(options);
  const Mesh& m = b.scene.model;
  b.texture = makeProceduralTexture({.width = kAtlasW, .height = kAtlasH});
  b.texture8 = toSrgb8(b.texture);
  const MipPyramid texture = MipPyramid::build(b.texture);
  auto photo = SyntheticPhoto::render(b.scene.object, m.uvs, m.face_uvs, texture, b.scene.camera,
                                      {b.scene.image_width, b.scene.image_height, 2});
  EXPECT_TRUE(photo.hasValue()) << photo.status().toString();
  b.photo.emplace(std::move(*photo));
  b.pyramid = MipPyramid::build(b.photo->image());
  b.atlas_w = generated ? generated->width : kAtlasW;
  b.atlas_h = generated ? generated->height : kAtlasH;
  b.atlas_uvs = generated ? generated->uvs : m.uvs;
  b.atlas_face_uvs = generated ? generated->face_uvs : m.face_uvs;
  b.texels = texelSurfacePoints(b.atlas_w, b.atlas_h, b.atlas_uvs, b.atlas_face_uvs);
  if (!generated) {
    b.reference8 = b.texture8;
  } else {
    // The texture at each texel's surface point, through the model's own UVs (bilinear: the
    // reference itself is resampled once, a small part of the error measured).
    b.reference8.assign(b.texels.face.size() * 3, 0);
    for (size_t k = 0; k < b.texels.face.size(); ++k) {
      const int32_t f = b.texels.face[k];
      if (f < 0) continue;
      Eigen::Vector2d uv = Eigen::Vector2d::Zero();
      for (int c = 0; c < 3; ++c) uv += double(b.texels.bary[k][c]) * m.uvs.row(m.face_uvs(f, c)).transpose();
      const Eigen::Vector4f t = texture.sample(float(uv.x() * kAtlasW), float(uv.y() * kAtlasH), 0.0f);
      for (int c = 0; c < 3; ++c) b.reference8[3 * k + c] = quantize8(linearToSrgb(t[c]));
    }
  }
  // Per face, the true atlas → photo Jacobian (atlas corners vs the true projections).
  std::vector<uint8_t> face_resolved(static_cast<size_t>(m.numFaces()), 0);
  const Eigen::Vector2d size(b.atlas_w, b.atlas_h);
  for (int32_t f = 0; f < m.numFaces(); ++f) {
    auto a = [&](int k) {
      return Eigen::Vector2d(b.atlas_uvs.row(b.atlas_face_uvs(f, k)).transpose().cwiseProduct(size));
    };
    auto t = [&](int k) { return Eigen::Vector2d(b.scene.truth.row(m.faces(f, k)).transpose()); };
    Eigen::Matrix2d A, T;
    A << a(1) - a(0), a(2) - a(0);
    T << t(1) - t(0), t(2) - t(0);
    if (std::abs(A.determinant()) < 1e-12) continue;  // no atlas area (the own layout's caps)
    face_resolved[f] = Eigen::JacobiSVD<Eigen::Matrix2d>(T * A.inverse()).singularValues()[1] >= 1.0;
  }
  b.truly_visible.assign(b.texels.face.size(), 0);
  b.resolved.assign(b.texels.face.size(), 0);
  for (size_t k = 0; k < b.texels.face.size(); ++k) {
    if (b.texels.face[k] < 0) continue;
    b.truly_visible[k] = b.photo->visible(b.texels.at(static_cast<int64_t>(k)));
    b.resolved[k] = b.truly_visible[k] && face_resolved[b.texels.face[k]];
  }
  auto solver = MappingSolver::create(m);
  EXPECT_TRUE(solver.hasValue()) << solver.status().toString();
  b.solver.emplace(std::move(*solver));
  EXPECT_TRUE(b.solver->setConstraints(b.scene.constraints).isOk());
  return b;
}

double psnr(double sse, int64_t values) {
  return values ? 10 * std::log10(255.0 * 255.0 * double(values) / std::max(sse, 1e-9)) : 0;
}

struct Score {
  double psnr = 0;           // painted texels
  double psnr_visible = 0;   // painted and truly visible
  double psnr_resolved = 0;  // painted, truly visible and resolved
  double precision = 0;      // painted texels that are truly visible
  double recall = 0;         // truly visible texels that are painted
};

Score score(const Bench& b, const Image8& atlas) {
  double sse = 0, sse_visible = 0, sse_resolved = 0;
  int64_t painted = 0, both = 0, visible = 0, resolved = 0;
  for (size_t k = 0; k < b.texels.face.size(); ++k) {
    if (b.texels.face[k] < 0) continue;  // outside every chart (gutter)
    const bool p = atlas.rgba[4 * k + 3] > 0, v = b.truly_visible[k];
    visible += v;
    if (!p) continue;
    double e = 0;
    for (int c = 0; c < 3; ++c) {
      const double d = double(atlas.rgba[4 * k + c]) - double(b.reference8[3 * k + c]);
      e += d * d;
    }
    ++painted;
    sse += e;
    if (!v) continue;
    ++both;
    sse_visible += e;
    if (b.resolved[k]) {
      ++resolved;
      sse_resolved += e;
    }
  }
  return {psnr(sse, 3 * painted), psnr(sse_visible, 3 * both), psnr(sse_resolved, 3 * resolved),
          painted ? double(both) / painted : 0, visible ? double(both) / visible : 0};
}

// `local`: local culling (issue 5); off by default here, so the issue 3 figures are the paper's
// D-Buffer alone.
Score paintAndScore(const Bench& b, const MipPyramid& photo, const Mapping& mapping, bool use_dbuffer,
                    bool local = false) {
  auto renderer = render::createCpuRenderer();
  const AtlasLayout layout{b.atlas_w, b.atlas_h, &b.atlas_uvs, &b.atlas_face_uvs};
  StickerLayerInput sticker{&photo, &mapping, use_dbuffer, {}};
  sticker.local.enabled = local;
  auto result = paintAtlas(*renderer, b.scene.model, layout, {&sticker, 1});
  EXPECT_TRUE(result.hasValue()) << result.status().toString();
  return result.hasValue() ? score(b, result->atlas) : Score{};
}
Score paintAndScore(const Bench& b, const Mapping& mapping, bool use_dbuffer = true, bool local = false) {
  return paintAndScore(b, b.pyramid, mapping, use_dbuffer, local);
}

// What painting without registration scores: the texture against copies of itself moved by
// offsets unrelated to its periods (mean squared error over the offsets), over all texels.
double unregisteredPsnr(const Bench& b) {
  const int offsets[4][2] = {{37, 23}, {150, 91}, {301, 200}, {555, 333}};
  double sse = 0;
  for (const auto& o : offsets)
    for (int j = 0; j < kAtlasH; ++j)
      for (int i = 0; i < kAtlasW; ++i) {
        const size_t a = size_t(j) * kAtlasW + i, c = size_t((j + o[1]) % kAtlasH) * kAtlasW + (i + o[0]) % kAtlasW;
        for (int ch = 0; ch < 3; ++ch) {
          const double d = double(b.texture8[3 * a + ch]) - double(b.texture8[3 * c + ch]);
          sse += d * d;
        }
      }
  return psnr(sse, int64_t{4} * 3 * kAtlasW * kAtlasH);
}

void record(const std::string& name, const Score& s) {
  ::testing::Test::RecordProperty(name + "_psnr", std::to_string(s.psnr));
  ::testing::Test::RecordProperty(name + "_psnr_visible", std::to_string(s.psnr_visible));
  ::testing::Test::RecordProperty(name + "_psnr_resolved", std::to_string(s.psnr_resolved));
  ::testing::Test::RecordProperty(name + "_precision", std::to_string(s.precision));
  ::testing::Test::RecordProperty(name + "_recall", std::to_string(s.recall));
}

void print(const char* name, const Score& s) {
  std::printf("%-34s PSNR %6.2f dB  visible %6.2f  resolved %6.2f   precision %.4f  recall %.4f\n", name, s.psnr,
              s.psnr_visible, s.psnr_resolved, s.precision, s.recall);
}

TEST(PaintGroundTruth, RecoveredMappingsRepaintTheKnownTextureOfAWarpedObject) {
  const auto t0 = std::chrono::steady_clock::now();
  Bench b = makeBench({});
  const double unregistered = unregisteredPsnr(b);
  int64_t visible = 0, resolved = 0;
  for (size_t k = 0; k < b.truly_visible.size(); ++k) {
    visible += b.truly_visible[k];
    resolved += b.resolved[k];
  }
  std::printf(
      "warped object: %lld of %d texels truly visible, %lld of them resolved; unregistered texture PSNR "
      "%.2f dB\n",
      static_cast<long long>(visible), kAtlasW * kAtlasH, static_cast<long long>(resolved), unregistered);
  RecordProperty("unregistered_psnr", std::to_string(unregistered));
  const MappingMode modes[4] = {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine,
                                MappingMode::kGlobalPerspective};
  Score on[4], off[4];
  for (int m = 0; m < 4; ++m) {
    auto mapping = b.solver->solve(modes[m]);
    ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
    on[m] = paintAndScore(b, **mapping, true);
    off[m] = paintAndScore(b, **mapping, false);
    const std::string name = toString(modes[m]);
    print((name + ", D-Buffer").c_str(), on[m]);
    print((name + ", no D-Buffer").c_str(), off[m]);
    record(name, on[m]);
    record(name + "_no_dbuffer", off[m]);
  }
  std::printf("%.2f s\n", secondsSince(t0));
  const Score &affine = on[0], &similarity = on[1], &global_affine = on[2];
  // Registration (resolved texels). Measured 18.0 / 14.5 / 13.7 dB for affine / similarity /
  // global-affine against 10.85 unregistered, in the order of their reprojection errors (5.4 /
  // 12.7 / 19.9 px, photo_scene_test): local cameras beat one global camera.
  EXPECT_GT(affine.psnr_resolved, global_affine.psnr_resolved + 3.0);
  EXPECT_GT(similarity.psnr_resolved, global_affine.psnr_resolved + 0.3);
  for (int m = 0; m < 3; ++m) EXPECT_GT(on[m].psnr_resolved, unregistered + 2.5) << toString(modes[m]);
  // All painted texels (measured 12.2 / 10.8 / 10.7 dB): the unresolved margins along the
  // silhouettes (half the visible texels; the photo gives them a local mean, about 3 dB better
  // than unregistered whatever the mapping) and the slivers the D-Buffer lets through weigh in.
  // Affine stays clear of no registration; the D-Buffer helps every mode.
  EXPECT_GT(affine.psnr, unregistered + 1.0);
  EXPECT_GT(affine.psnr, similarity.psnr);
  // Coverage. With the D-Buffer nearly every truly visible texel is painted; what else is painted
  // is the strong-perspective sliver between the true silhouette and T's fold (dbuffer_scenes_test):
  // measured precision 0.90 / 0.84 / 0.91, recall 1.000 / 0.997 / 1.000.
  const double precision_floor[3] = {0.88, 0.82, 0.89};
  for (int m = 0; m < 3; ++m) {
    EXPECT_GT(on[m].precision, precision_floor[m]) << toString(modes[m]);
    EXPECT_GT(on[m].recall, 0.99) << toString(modes[m]);
    // Without it the back is painted as well: precision falls to the visible share (0.45).
    EXPECT_LT(off[m].precision, 0.5) << toString(modes[m]);
    EXPECT_GT(off[m].recall, 0.99) << toString(modes[m]);
    EXPECT_GT(on[m].psnr, off[m].psnr) << toString(modes[m]);
  }
}

TEST(PaintGroundTruth, AGeneratedAtlasIsPaintedAsWellAsTheModelsOwnLayout) {
  // The same scene painted into an atlas from core/atlas (charts, LSCM, packing; 1024 x 1024, 4
  // texel gutter) instead of the model's own UVs: the painting must not care which layout it
  // fills. The reference colour of a texel is the texture at its surface point.
  const auto t0 = std::chrono::steady_clock::now();
  AtlasOptions ao;
  ao.size = 1024;
  auto atlas = generateAtlas(makePhotoScene().model, ao);
  ASSERT_TRUE(atlas.hasValue()) << atlas.status().toString();
  Bench b = makeBench({}, &*atlas);
  auto mapping = b.solver->solve(MappingMode::kAffine);
  ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
  const Score on = paintAndScore(b, **mapping, true), off = paintAndScore(b, **mapping, false);
  std::printf("generated atlas: %d charts, utilization %.3f\n", atlas->stats.charts, atlas->stats.utilization);
  print("generated atlas, affine, D-Buffer", on);
  print("generated atlas, affine, no D-Buffer", off);
  record("generated_affine", on);
  record("generated_affine_no_dbuffer", off);
  // Unlike the own layout, this atlas has the caps (the own layout gives them no area). Neither is
  // visible in the photo (the camera is below the top plane, above the bottom one), but the local
  // cameras, fitted to constraints on the side of a tapered object, look at the top cap slightly
  // from above: T shows it, and the D-Buffer (which knows only T and F) paints it. So precision
  // is measured on the side, and the caps apart.
  const PhotoSceneOptions defaults;
  const int32_t bottom = (defaults.segments + 1) * (defaults.stacks + 1), top = bottom + 1;  // cap centres
  int64_t side_painted = 0, side_false = 0, top_cap = 0, top_painted = 0, bottom_cap = 0, bottom_painted = 0;
  {
    auto renderer = render::createCpuRenderer();
    const AtlasLayout layout{b.atlas_w, b.atlas_h, &b.atlas_uvs, &b.atlas_face_uvs};
    StickerLayerInput sticker{&b.pyramid, *mapping, true, {}};
    sticker.local.enabled = false;
    auto r = paintAtlas(*renderer, b.scene.model, layout, {&sticker, 1});
    ASSERT_TRUE(r.hasValue()) << r.status().toString();
    for (size_t k = 0; k < b.texels.face.size(); ++k) {
      const int32_t f = b.texels.face[k];
      if (f < 0) continue;
      const bool p = r->atlas.rgba[4 * k + 3] > 0;
      const int32_t highest = b.scene.model.faces.row(f).maxCoeff();
      if (highest == top) {
        ++top_cap;
        top_painted += p;
      } else if (highest == bottom) {
        ++bottom_cap;
        bottom_painted += p;
      } else {
        side_painted += p;
        side_false += p && !b.truly_visible[k];
      }
    }
  }
  const double side_precision = 1.0 - double(side_false) / side_painted;
  std::printf(
      "generated atlas: side precision %.4f; painted: top cap %.4f, bottom cap %.4f (neither visible); %.2f s\n",
      side_precision, double(top_painted) / top_cap, double(bottom_painted) / bottom_cap, secondsSince(t0));
  RecordProperty("generated_affine_side_precision", std::to_string(side_precision));
  RecordProperty("generated_affine_top_cap_painted", std::to_string(double(top_painted) / top_cap));
  // Measured: resolved PSNR 18.2 dB (own layout 18.0), side precision 0.90 (as the own layout),
  // recall 0.999; top cap 0.89, bottom cap 0.002 painted; overall precision 0.698. (With the heat
  // method on the input triangles the top cap was painted at 0.62 and the precision was 0.75: its
  // distances to the side's constraints were 29% short at the cap's centre, now 11%; the cap, seen
  // at a grazing angle from above, wins more D-Buffer pixels with distances closer to the truth.)
  EXPECT_GT(on.psnr_resolved, 17.0);
  EXPECT_GT(side_precision, 0.88);
  EXPECT_GT(on.recall, 0.99);
  EXPECT_LT(double(bottom_painted) / bottom_cap, 0.01);
  EXPECT_GT(on.precision, 0.67);
  EXPECT_LT(off.precision, 0.5);
}

TEST(PaintGroundTruth, IdentityUnderAWeakPerspectiveCameraIsNearlyLossless) {
  // Object = model, camera 200 units away with a 50000 px focal length (depth range 1% of the
  // distance): the photo shows the model at about 1.5 px per texel facing the camera. Painting it
  // back with the true projection T = P v must reproduce the texture up to the blur of the two
  // resamplings (texture → photo → atlas), and any convention error in the chain (photo renderer,
  // layer geometry, rasterizer, mip sampler) shows: the PSNR must peak at zero sub-pixel offset.
  PhotoSceneOptions o;
  o.object_radius_bottom = o.object_radius_top = o.model_radius;
  o.object_height = o.model_height;
  o.object_bend = 0.0;
  o.camera_distance = 200.0;
  o.focal_px = 50000.0;
  const auto t0 = std::chrono::steady_clock::now();
  Bench b = makeBench(o);
  auto affine = b.solver->solve(MappingMode::kAffine);
  ASSERT_TRUE(affine.hasValue()) << affine.status().toString();
  Mapping truth = **affine;  // F from the constraints (for the D-Buffer), T replaced by the truth
  truth.image = b.scene.truth;
  const Score exact = paintAndScore(b, truth);
  const Score recovered = paintAndScore(b, **affine);
  print("identity, true T", exact);
  print("identity, affine T", recovered);
  record("identity_true", exact);
  record("identity_affine", recovered);
  // Sub-pixel offsets of T in x and y.
  double shifted[4];
  const double dx[4] = {-0.25, 0.25, 0, 0}, dy[4] = {0, 0, -0.25, 0.25};
  for (int k = 0; k < 4; ++k) {
    Mapping m = truth;
    m.image.col(0).array() += dx[k];
    m.image.col(1).array() += dy[k];
    shifted[k] = paintAndScore(b, m).psnr_resolved;
  }
  std::printf("identity, T offset by (-1/4, 0) (1/4, 0) (0, -1/4) (0, 1/4) px: resolved PSNR %.2f %.2f %.2f %.2f dB\n",
              shifted[0], shifted[1], shifted[2], shifted[3]);
  // v flip: T flipped alone (the classic bug) against photo and T flipped together (a no-op).
  Mapping flipped = truth;
  flipped.image.col(1) = double(b.scene.image_height) - flipped.image.col(1).array();
  LinearImage upside_down = b.photo->image();
  const size_t row = size_t(upside_down.width) * 4;
  for (int j = 0; j < upside_down.height / 2; ++j)
    std::swap_ranges(upside_down.rgba.begin() + j * row, upside_down.rgba.begin() + (j + 1) * row,
                     upside_down.rgba.begin() + (upside_down.height - 1 - j) * row);
  const Score flip_t = paintAndScore(b, flipped);
  const Score flip_both = paintAndScore(b, MipPyramid::build(upside_down), flipped, true);
  std::printf("identity, T flipped in v: PSNR %.2f dB; photo and T flipped: %.2f dB; %.2f s\n", flip_t.psnr,
              flip_both.psnr, secondsSince(t0));
  RecordProperty("identity_flipped_t_psnr", std::to_string(flip_t.psnr));

  // Measured: true T 32.9 dB resolved (24.5 over all painted texels: the silhouettes, where the
  // photo squeezes up to hundreds of texels into a pixel), affine T 32.8; precision 1.000, recall
  // 0.975 (the D-Buffer's fold band along the silhouettes, see dbuffer_scenes_test).
  EXPECT_GT(exact.psnr_resolved, 30.0);
  EXPECT_GT(recovered.psnr_resolved, 30.0);
  EXPECT_GT(exact.psnr, 22.0);
  EXPECT_GT(exact.precision, 0.99);
  EXPECT_GT(exact.recall, 0.96);
  // A quarter pixel off in either axis costs 0.6 to 0.9 dB (measured); any bias in the chain
  // would move the peak away from zero.
  for (int k = 0; k < 4; ++k) EXPECT_LT(shifted[k], exact.psnr_resolved - 0.25) << k;
  EXPECT_NEAR(flip_both.psnr, exact.psnr, 0.01);
  EXPECT_LT(flip_t.psnr, 15.0) << "a v flip must be unmistakable";
}

// ---------------------------------------------------------------------------------------------
// Issue 5: visibility from the local cameras, view-angle blending, alpha masks.

TEST(PaintGroundTruth, LocalCullingRemovesTheSilhouetteFringe) {
  // The warped object under strong perspective with 12 constraints: the D-Buffer alone paints the
  // band between the true silhouette and T's fold (precision about 0.9); culling by the local
  // cameras' viewing directions removes it while keeping what is truly visible.
  Bench b = makeBench({});
  const MappingMode modes[3] = {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine};
  for (MappingMode mode : modes) {
    auto mapping = b.solver->solve(mode);
    ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
    const Score dbuffer = paintAndScore(b, **mapping, true, false);
    const Score culled = paintAndScore(b, **mapping, true, true);
    const Score culled_only = paintAndScore(b, **mapping, false, true);
    const std::string name = toString(mode);
    print((name + ", D-Buffer only").c_str(), dbuffer);
    print((name + ", D-Buffer + local culling").c_str(), culled);
    print((name + ", local culling only").c_str(), culled_only);
    record(name + "_local_cull", culled);
    // Measured (precision / recall, D-Buffer only -> with culling): affine 0.902 / 1.000 ->
    // 0.988 / 0.982; similarity 0.835 / 0.997 -> 0.892 / 0.982; global-affine 0.911 / 1.000 ->
    // 0.965 / 0.994. The similarity camera cannot stretch, so on this anisotropically deformed
    // object its rotation, and with it its viewing direction, is off (its mean reprojection error
    // is 12.7 px against 5.4 for affine); one global camera is right on average only.
    if (mode != MappingMode::kAffine) {
      EXPECT_GT(culled.precision, dbuffer.precision + 0.04) << name;
      EXPECT_GE(culled.recall, 0.97) << name;
      continue;
    }
    EXPECT_GE(culled.precision, 0.97) << name;
    EXPECT_GE(culled.recall, 0.97) << name;
    EXPECT_GT(culled.precision, dbuffer.precision + 0.05) << name;
    EXPECT_GT(culled.psnr, dbuffer.psnr) << name;
  }
}

// A second photo of the same object from another side, with its own constraints and ground truth.
struct SecondView {
  PhotoScene scene;
  std::optional<SyntheticPhoto> photo;
  MipPyramid pyramid;
  std::vector<uint8_t> truly_visible;  // per atlas texel of the bench
};

SecondView makeSecondView(const Bench& b, PhotoSceneOptions o, double azimuth) {
  SecondView v;
  o.camera_azimuth = azimuth;
  v.scene = makePhotoScene(o);
  const MipPyramid texture = MipPyramid::build(b.texture);
  auto photo = SyntheticPhoto::render(v.scene.object, b.scene.model.uvs, b.scene.model.face_uvs, texture,
                                      v.scene.camera, {v.scene.image_width, v.scene.image_height, 2});
  EXPECT_TRUE(photo.hasValue()) << photo.status().toString();
  v.photo.emplace(std::move(*photo));
  v.pyramid = MipPyramid::build(v.photo->image());
  v.truly_visible.assign(b.texels.face.size(), 0);
  for (size_t k = 0; k < b.texels.face.size(); ++k)
    if (b.texels.face[k] >= 0) v.truly_visible[k] = v.photo->visible(b.texels.at(static_cast<int64_t>(k)));
  return v;
}

// PSNR over a set of texels, unpainted ones counted with the colour the atlas gives them (the base).
double psnrOver(const Bench& b, const Image8& atlas, const std::vector<uint8_t>& set) {
  double sse = 0;
  int64_t n = 0;
  for (size_t k = 0; k < set.size(); ++k) {
    if (!set[k]) continue;
    for (int c = 0; c < 3; ++c) {
      const double d = double(atlas.rgba[4 * k + c]) - double(b.reference8[3 * k + c]);
      sse += d * d;
    }
    n += 3;
  }
  return psnr(sse, n);
}

TEST(PaintGroundTruth, TwoStickersBlendByViewAngleAndFeathering) {
  // Two photos of the warped object, each with its own 12 constraints and mapping, painted
  // together: front and back (180 degrees apart: under this perspective no surface is seen by
  // both, only each photo's fringe overlaps the other's view), and front and back-left (120
  // degrees: a wide band seen by both, obliquely). Three pipelines: the D-Buffer alone (equal
  // weights), the D-Buffer with feathering (issue 3), and the D-Buffer with local culling,
  // feathering and view-angle weights (issue 5). PSNR over the texels truly seen by either photo
  // (unpainted ones count with the base colour), and over those seen by both.
  const auto t0 = std::chrono::steady_clock::now();
  Bench b = makeBench({});
  auto front_map = b.solver->solve(MappingMode::kAffine);
  ASSERT_TRUE(front_map.hasValue());
  const Mapping front_mapping = **front_map;
  for (double azimuth : {180.0, 120.0}) {
    const SecondView back = makeSecondView(b, {}, azimuth);
    auto back_solver = MappingSolver::create(b.scene.model);
    ASSERT_TRUE(back_solver.hasValue());
    ASSERT_TRUE(back_solver->setConstraints(back.scene.constraints).isOk());
    auto back_map = back_solver->solve(MappingMode::kAffine);
    ASSERT_TRUE(back_map.hasValue());
    const Mapping back_mapping = **back_map;

    std::vector<uint8_t> either(b.truly_visible.size()), both(b.truly_visible.size());
    int64_t n_either = 0, n_both = 0;
    for (size_t k = 0; k < either.size(); ++k) {
      either[k] = b.truly_visible[k] || back.truly_visible[k];
      both[k] = b.truly_visible[k] && back.truly_visible[k];
      n_either += either[k];
      n_both += both[k];
    }
    struct Result {
      double psnr_either, psnr_both, precision;
    };
    auto run = [&](bool local, double feather_radius, bool view_weight = true) {
      auto renderer = render::createCpuRenderer();
      const AtlasLayout layout{b.atlas_w, b.atlas_h, &b.atlas_uvs, &b.atlas_face_uvs};
      PaintOptions po;
      po.feather.radius = feather_radius;
      StickerLayerInput s[2] = {{&b.pyramid, &front_mapping, true, {}}, {&back.pyramid, &back_mapping, true, {}}};
      for (StickerLayerInput& x : s) {
        x.local.enabled = local;
        x.local.view_weight = local && view_weight;
      }
      auto r = paintAtlas(*renderer, b.scene.model, layout, s, std::nullopt, po);
      EXPECT_TRUE(r.hasValue()) << r.status().toString();
      if (!r) return Result{};
      int64_t painted = 0, right = 0;
      for (size_t k = 0; k < either.size(); ++k) {
        if (b.texels.face[k] < 0 || r->atlas.rgba[4 * k + 3] == 0) continue;
        ++painted;
        right += either[k];
      }
      return Result{psnrOver(b, r->atlas, either), n_both ? psnrOver(b, r->atlas, both) : 0.0,
                    painted ? double(right) / painted : 0};
    };
    const Result dbuffer = run(false, 0.0);
    const Result feathered = run(false, FeatherOptions{}.radius);
    const Result blended = run(true, FeatherOptions{}.radius);
    const Result unweighted = run(true, FeatherOptions{}.radius, false);  // culling, no view weights
    std::printf("two stickers %.0f deg apart: %lld texels seen by either photo, %lld by both\n", azimuth,
                static_cast<long long>(n_either), static_cast<long long>(n_both));
    for (const auto& [name, r] :
         {std::pair{"D-Buffer alone", dbuffer}, std::pair{"D-Buffer + feathering", feathered},
          std::pair{"+ local culling", unweighted}, std::pair{"+ local culling and view weights", blended}})
      std::printf("  %-34s PSNR %.2f dB (seen by either), %.2f dB (seen by both), precision %.4f\n", name,
                  r.psnr_either, r.psnr_both, r.precision);
    const std::string tag = "two_stickers_" + std::to_string(int(azimuth));
    RecordProperty(tag + "_psnr_dbuffer", std::to_string(dbuffer.psnr_either));
    RecordProperty(tag + "_psnr_feathered", std::to_string(feathered.psnr_either));
    RecordProperty(tag + "_psnr_blended", std::to_string(blended.psnr_either));
    // Measured: 180 deg 13.16 / 13.16 / 13.34 dB; 120 deg 13.80 / 13.91 / 14.49 dB, and over the
    // band both see 13.19 / 13.26 / 15.90 dB.
    EXPECT_GT(blended.psnr_either, dbuffer.psnr_either + 0.1) << azimuth;
    EXPECT_GT(blended.psnr_either, feathered.psnr_either + 0.1) << azimuth;
    EXPECT_GT(blended.precision, 0.98) << azimuth;
    if (azimuth == 120.0) {
      ASSERT_GT(n_both, 20000) << "the two photos must overlap";
      EXPECT_GT(blended.psnr_either, feathered.psnr_either + 0.3);
      EXPECT_GT(blended.psnr_both, dbuffer.psnr_both + 1.5);
      EXPECT_GT(blended.psnr_both, feathered.psnr_both + 1.5);
      EXPECT_GT(blended.psnr_both, unweighted.psnr_both + 0.3);  // the view weights' own share
    }
  }
  std::printf("%.2f s\n", secondsSince(t0));
}

TEST(PaintGroundTruth, ACutOutPhotoOrAMaskPaintsNoBackground) {
  // The photo of the warped object on its green background (PhotoRenderOptions: a green the
  // texture never contains), painted with neither D-Buffer nor culling, so that every texel T
  // maps inside the photo is painted, the background around the silhouettes included. The same
  // photo as a cut-out (background alpha 0), and the opaque photo with a mask image (the object
  // rendered white on black), must paint no background colour.
  Bench b = makeBench({});
  auto mapping = b.solver->solve(MappingMode::kAffine);
  ASSERT_TRUE(mapping.hasValue());
  const Mesh& m = b.scene.model;
  const MipPyramid texture = MipPyramid::build(b.texture);
  PhotoRenderOptions cut{b.scene.image_width, b.scene.image_height, 2};
  cut.background[3] = 0.0f;
  auto cutout = SyntheticPhoto::render(b.scene.object, m.uvs, m.face_uvs, texture, b.scene.camera, cut);
  ASSERT_TRUE(cutout.hasValue());
  LinearImage white;
  white.width = white.height = 4;
  white.rgba.assign(64, 65535);
  PhotoRenderOptions black{b.scene.image_width, b.scene.image_height, 2};
  black.background = {0.0f, 0.0f, 0.0f, 1.0f};
  auto silhouette = SyntheticPhoto::render(b.scene.object, m.uvs, m.face_uvs, MipPyramid::build(white),
                                           b.scene.camera, black);
  ASSERT_TRUE(silhouette.hasValue());
  LinearImage masked = b.photo->image();
  ASSERT_TRUE(applyMask(masked, silhouette->image()).isOk());

  auto paintWith = [&](const MipPyramid& photo) {
    auto renderer = render::createCpuRenderer();
    const AtlasLayout layout{b.atlas_w, b.atlas_h, &b.atlas_uvs, &b.atlas_face_uvs};
    StickerLayerInput s{&photo, &**mapping, false, {}};
    s.local.enabled = false;
    auto r = paintAtlas(*renderer, m, layout, {&s, 1});
    EXPECT_TRUE(r.hasValue()) << r.status().toString();
    return r.hasValue() ? std::move(r->atlas) : Image8{};
  };
  // Background-coloured texels: within 60 (sRGB 8-bit, Euclidean) of the background green.
  auto count = [&](const Image8& atlas, int64_t& painted) {
    int64_t green = 0;
    painted = 0;
    for (size_t k = 0; k < b.texels.face.size(); ++k) {
      if (b.texels.face[k] < 0 || atlas.rgba[4 * k + 3] == 0) continue;
      ++painted;
      const double dr = atlas.rgba[4 * k], dg = atlas.rgba[4 * k + 1] - 204.0, db = atlas.rgba[4 * k + 2] - 51.0;
      green += dr * dr + dg * dg + db * db < 60.0 * 60.0;
    }
    return green;
  };
  int64_t painted_opaque = 0, painted_cutout = 0, painted_masked = 0;
  const int64_t green_opaque = count(paintWith(b.pyramid), painted_opaque);
  const int64_t green_cutout = count(paintWith(MipPyramid::build(cutout->image())), painted_cutout);
  const int64_t green_masked = count(paintWith(MipPyramid::build(std::move(masked))), painted_masked);
  std::printf("background-green texels: opaque photo %lld of %lld painted, cut-out %lld of %lld, masked %lld of %lld\n",
              static_cast<long long>(green_opaque), static_cast<long long>(painted_opaque),
              static_cast<long long>(green_cutout), static_cast<long long>(painted_cutout),
              static_cast<long long>(green_masked), static_cast<long long>(painted_masked));
  EXPECT_GT(green_opaque, 5000);  // the control: without a mask the background is painted
  EXPECT_EQ(green_cutout, 0);
  EXPECT_EQ(green_masked, 0);
  // What T maps onto the background is left unpainted, the object itself still is.
  EXPECT_LT(painted_cutout, painted_opaque - green_opaque / 2);
  EXPECT_GT(painted_cutout, painted_opaque / 3);
  EXPECT_NEAR(double(painted_masked), double(painted_cutout), 0.01 * painted_cutout);
}

}  // namespace
}  // namespace flexi
