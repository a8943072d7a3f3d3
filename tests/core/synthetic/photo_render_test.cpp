// The synthetic photo renderer the painting ground truth is built on: its conventions (pixel
// centres, UV orientation), perspective-correct texturing, the depth test, true visibility and the
// anti-aliasing of edges.

#include "core/synthetic/photo_render.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "core/mesh/primitives.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"

namespace flexi {
namespace {

// Pinhole camera at the origin looking down +z, image y down: q = (f x / z + cx, f y / z + cy).
ProjectionMatrix pinhole(double f, double cx, double cy) {
  ProjectionMatrix P = ProjectionMatrix::Zero();
  P << f, 0, cx, 0, 0, f, cy, 0, 0, 0, 1, 0;
  return P;
}

// A quad (two triangles) with corners p00 (uv 0,0), p10 (uv 1,0), p11 (uv 1,1), p01 (uv 0,1).
Mesh quad(const Eigen::Vector3d& p00, const Eigen::Vector3d& p10, const Eigen::Vector3d& p11,
          const Eigen::Vector3d& p01) {
  Mesh m;
  m.positions.resize(4, 3);
  m.positions << p00.transpose(), p10.transpose(), p11.transpose(), p01.transpose();
  m.faces.resize(2, 3);
  m.faces << 0, 1, 2, 0, 2, 3;
  m.uvs.resize(4, 2);
  m.uvs << 0, 0, 1, 0, 1, 1, 0, 1;
  m.face_uvs = m.faces;
  return m;
}

// A linear ramp texture: red = u, green = v at texel centres (bilinear and box-filtered mip levels
// of a linear function reproduce it exactly, up to 16-bit rounding).
LinearImage rampTexture(int w, int h) {
  LinearImage t{w, h, std::vector<uint16_t>(static_cast<size_t>(w) * h * 4)};
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      uint16_t* p = t.pixel(i, j);
      p[0] = static_cast<uint16_t>(std::lround((i + 0.5) / w * 65535));
      p[1] = static_cast<uint16_t>(std::lround((j + 0.5) / h * 65535));
      p[2] = 0;
      p[3] = 65535;
    }
  return t;
}

LinearImage constantTexture(uint16_t r, uint16_t g, uint16_t b) {
  LinearImage t{2, 2, std::vector<uint16_t>(16, 65535)};
  for (int k = 0; k < 4; ++k) {
    t.rgba[4 * k] = r;
    t.rgba[4 * k + 1] = g;
    t.rgba[4 * k + 2] = b;
  }
  return t;
}

TEST(SyntheticPhoto, AFrontoParallelQuadShowsItsTextureTexelForTexel) {
  // The quad projects exactly onto pixels [100, 300) x [50, 250) of a 400 x 300 photo, its texture
  // is 200 x 200: one texel per pixel, texel (0, 0) (uv top-left) at pixel (100, 50). With one
  // sample per pixel the sample sits on a texel centre, where the bilinear weights are 0, so the
  // photo must equal the texture exactly (up to float rounding of the interpolated UV, far below
  // one 16-bit step). A half-pixel offset or a v flip would fail on every glyph and checker edge.
  const double f = 500, z = 10;
  auto back = [&](double x, double y) { return Eigen::Vector3d((x - 200) * z / f, (y - 150) * z / f, z); };
  const Mesh m = quad(back(100, 50), back(300, 50), back(300, 250), back(100, 250));
  const LinearImage tex =
      makeProceduralTexture({.width = 200, .height = 200, .cell_size = 25, .glyph_unit = 3, .softness = 1});
  PhotoRenderOptions o{.width = 400, .height = 300, .supersample = 1};
  auto photo = SyntheticPhoto::render(m, m.uvs, m.face_uvs, MipPyramid::build(tex), pinhole(f, 200, 150), o);
  ASSERT_TRUE(photo.hasValue()) << photo.status().toString();
  int worst = 0;
  for (int j = 0; j < 200; ++j)
    for (int i = 0; i < 200; ++i)
      for (int c = 0; c < 4; ++c)
        worst = std::max(worst, std::abs(int(photo->image().pixel(100 + i, 50 + j)[c]) - int(tex.pixel(i, j)[c])));
  EXPECT_LE(worst, 1);
  // Outside the quad: the background, exactly.
  const uint16_t* bg = photo->image().pixel(99, 150);
  EXPECT_EQ(bg[0], 0);
  EXPECT_EQ(bg[1], static_cast<uint16_t>(0.6038f * 65535.0f + 0.5f));
  EXPECT_EQ(photo->coveredSamples(), 200 * 200);
  EXPECT_NEAR(photo->depth(SurfacePoint::atVertex(0)), z, 1e-12);
  EXPECT_NEAR((photo->project(SurfacePoint::atVertex(2)) - Eigen::Vector2d(300, 250)).norm(), 0, 1e-9);
}

TEST(SyntheticPhoto, TexturingIsPerspectiveCorrect) {
  // A quad slanted in depth (z from 2 at its left edge to 8 at its right): the screen midpoint is
  // far from the UV midpoint. At every pixel the rendered (u, v) (read from a ramp texture) must
  // match the ray-plane intersection. Affine screen-space interpolation would be off by up to
  // 0.33 in u here. Measured 1.5e-5 (one 16-bit step); the tolerance, 1e-4, leaves room for float
  // barycentrics and the rasterizer's 1/256-pixel vertex snapping.
  const Eigen::Vector3d p00(-1, -1, 2), p10(1, -1, 8), p11(1, 1, 8), p01(-1, 1, 2);
  const Mesh m = quad(p00, p10, p11, p01);
  const ProjectionMatrix P = pinhole(300, 200, 200);
  PhotoRenderOptions o{.width = 400, .height = 400, .supersample = 1};
  auto photo = SyntheticPhoto::render(m, m.uvs, m.face_uvs, MipPyramid::build(rampTexture(1024, 1024)), P, o);
  ASSERT_TRUE(photo.hasValue()) << photo.status().toString();
  double worst = 0, worst_affine = 0;
  int checked = 0;
  for (int j = 0; j < 400; ++j)
    for (int i = 0; i < 400; ++i) {
      // Ray through the pixel centre, d = ((x - cx)/f, (y - cy)/f, 1); plane x = -1 + (z - 2) / 3.
      const double dx = (i + 0.5 - 200) / 300, dy = (j + 0.5 - 200) / 300;
      const double zz = (5.0 / 3.0) / (1.0 / 3.0 - dx);  // solves dx z = -1 + (z - 2) / 3
      if (!(zz > 2 && zz < 8)) continue;
      const double u = (zz - 2) / 6, v = (dy * zz + 1) / 2;
      if (u < 0.05 || u > 0.95 || v < 0.05 || v > 0.95) continue;  // clamp-to-edge zone of coarse levels
      const uint16_t* p = photo->image().pixel(i, j);
      worst = std::max({worst, std::abs(p[0] / 65535.0 - u), std::abs(p[1] / 65535.0 - v)});
      // What affine interpolation in screen space would give for u: the screen x fraction.
      const double x0 = 300 * -1.0 / 2 + 200, x1 = 300 * 1.0 / 8 + 200;
      worst_affine = std::max(worst_affine, std::abs((i + 0.5 - x0) / (x1 - x0) - u));
      ++checked;
    }
  EXPECT_GT(checked, 10000);
  EXPECT_LT(worst, 1e-4);
  EXPECT_GT(worst_affine, 0.2) << "the scene does not discriminate perspective-correct interpolation";
}

TEST(SyntheticPhoto, TheNearestSurfaceWinsWhateverTheFaceOrder) {
  // Two quads overlapping in the image: the far one red (texture column 0), the near one blue. In
  // the overlap the photo is blue for both face orders; visible() agrees.
  LinearImage tex{2, 1, {65535, 0, 0, 65535, 0, 0, 65535, 65535}};
  auto scene = [](bool near_first) {
    const double f = 400;
    auto at = [&](double x, double y, double z) { return Eigen::Vector3d((x - 200) * z / f, (y - 200) * z / f, z); };
    Mesh far = quad(at(50, 50, 20), at(250, 50, 20), at(250, 250, 20), at(50, 250, 20));
    Mesh near = quad(at(150, 150, 10), at(350, 150, 10), at(350, 350, 10), at(150, 350, 10));
    Mesh m;
    m.positions.resize(8, 3);
    m.positions << (near_first ? near : far).positions, (near_first ? far : near).positions;
    m.faces.resize(4, 3);
    m.faces << 0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7;
    // UVs: the far quad samples texel 0 (u = 0.25), the near one texel 1 (u = 0.75).
    m.uvs.resize(2, 2);
    m.uvs << 0.25, 0.5, 0.75, 0.5;
    m.face_uvs.resize(4, 3);
    m.face_uvs.topRows(2).setConstant(near_first ? 1 : 0);
    m.face_uvs.bottomRows(2).setConstant(near_first ? 0 : 1);
    return m;
  };
  for (bool near_first : {false, true}) {
    const Mesh m = scene(near_first);
    auto photo =
        SyntheticPhoto::render(m, m.uvs, m.face_uvs, MipPyramid::build(tex), pinhole(400, 200, 200), {400, 400, 2});
    ASSERT_TRUE(photo.hasValue()) << photo.status().toString();
    const uint16_t* overlap = photo->image().pixel(200, 200);
    EXPECT_EQ(overlap[2], 65535) << "near_first " << near_first;
    EXPECT_EQ(overlap[0], 0) << "near_first " << near_first;
    EXPECT_EQ(photo->image().pixel(100, 100)[0], 65535);  // far quad alone
    const int32_t far_face = near_first ? 2 : 0, near_face = near_first ? 0 : 2;
    // Far quad's face 0 spans corners p00, p10, p11: its centroid projects near (183, 117) (not
    // overlapped); a point near p11 = (250, 250) is behind the near quad.
    EXPECT_TRUE(photo->visible(SurfacePoint::inFace(far_face, {1.0 / 3, 1.0 / 3, 1.0 / 3})));
    EXPECT_FALSE(photo->visible(SurfacePoint::inFace(far_face, {0.1, 0.1, 0.8})));
    EXPECT_TRUE(photo->visible(SurfacePoint::inFace(near_face, {0.1, 0.1, 0.8})));
    EXPECT_TRUE(photo->visible(SurfacePoint::inFace(near_face, {0.8, 0.1, 0.1})));
  }
}

TEST(SyntheticPhoto, VisibilityOfAConvexObjectIsItsFacing) {
  // On a convex polyhedron a point is visible iff its face faces the camera. PhotoScene's object
  // (tapered, slightly bent cylinder) is convex across its axis and bent too little to occlude
  // itself along it, so visible() must agree with the facing test but within a sub-pixel band
  // along the silhouettes: there a back face lies less than the depth tolerance (the visible
  // surface's change over 0.75 samples, large for the nearly edge-on faces there) behind the
  // front one, and visible() errs towards visible. So: no front-facing point is ever hidden, and
  // the few back-facing points taken as visible are all within 10° of edge-on (|cos| < 0.17).
  // Points within 3° of edge-on (|cos| < 0.05) are left out altogether.
  // (How fast this render is: bench/photo_render_bench.)
  const PhotoScene s = makePhotoScene();
  auto photo =
      SyntheticPhoto::render(s.object, s.model.uvs, s.model.face_uvs, MipPyramid::build(makeProceduralTexture()),
                             s.camera, {s.image_width, s.image_height, 2});
  ASSERT_TRUE(photo.hasValue()) << photo.status().toString();
  // The camera centre: P = K [R | -R C].
  const Eigen::Vector3d C = -s.camera.leftCols<3>().inverse() * s.camera.col(3);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int counted = 0, hidden_front = 0, visible_back = 0, visible_back_steep = 0, visible = 0;
  for (int32_t f = 0; f < s.object.numFaces(); ++f) {
    const Eigen::Vector3d a = s.object.positions.row(s.object.faces(f, 0)).transpose();
    const Eigen::Vector3d b = s.object.positions.row(s.object.faces(f, 1)).transpose();
    const Eigen::Vector3d c = s.object.positions.row(s.object.faces(f, 2)).transpose();
    const Eigen::Vector3d n = (b - a).cross(c - a);
    if (n.norm() == 0) continue;
    for (int k = 0; k < 3; ++k) {
      double b1 = U(rng), b2 = U(rng);
      if (b1 + b2 > 1) b1 = 1 - b1, b2 = 1 - b2;
      const Eigen::Vector3d bary(1 - b1 - b2, b1, b2);
      const Eigen::Vector3d p = bary[0] * a + bary[1] * b + bary[2] * c;
      const double cosine = n.normalized().dot((C - p).normalized());
      if (std::abs(cosine) < 0.05) continue;
      ++counted;
      const bool v = photo->visible(SurfacePoint::inFace(f, bary));
      visible += v;
      hidden_front += cosine > 0 && !v;
      visible_back += cosine < 0 && v;
      visible_back_steep += cosine < -0.17 && v;
    }
  }
  EXPECT_GT(counted, 20000);
  EXPECT_GT(visible, counted / 3);
  EXPECT_EQ(hidden_front, 0);
  EXPECT_EQ(visible_back_steep, 0);
  EXPECT_LE(visible_back, counted / 2000) << "measured 5 of 27000";  // silhouette slivers only
  // The scene's ground-truth projection and the renderer's agree.
  for (int32_t v : {0, 500, 2000, 4000})
    EXPECT_LT((photo->project(SurfacePoint::atVertex(v)) - s.truth.row(v).transpose()).norm(), 1e-9);
}

TEST(SyntheticPhoto, EdgesAreAntiAliased) {
  // A constant white quad whose left edge is at x = 100.5: with 2 x 2 samples (at x + 0.25 and
  // x + 0.75) column 100 has half its samples on the quad, so it is the mean of white and the
  // background; column 101 is white, column 99 background.
  const double f = 500, z = 10;
  auto back = [&](double x, double y) { return Eigen::Vector3d((x - 200) * z / f, (y - 150) * z / f, z); };
  const Mesh m = quad(back(100.5, 50), back(300, 50), back(300, 250), back(100.5, 250));
  PhotoRenderOptions o{.width = 400, .height = 300, .supersample = 2, .background = {0, 0, 0, 1}};
  auto photo = SyntheticPhoto::render(m, m.uvs, m.face_uvs, MipPyramid::build(constantTexture(65535, 65535, 65535)),
                                      pinhole(f, 200, 150), o);
  ASSERT_TRUE(photo.hasValue()) << photo.status().toString();
  EXPECT_EQ(photo->image().pixel(99, 150)[0], 0);
  EXPECT_NEAR(photo->image().pixel(100, 150)[0], 32768, 1);
  EXPECT_EQ(photo->image().pixel(101, 150)[0], 65535);
}

TEST(SyntheticPhoto, RejectsBadInput) {
  const Mesh m = quad({-1, -1, 5}, {1, -1, 5}, {1, 1, 5}, {-1, 1, 5});
  const MipPyramid tex = MipPyramid::build(constantTexture(1, 2, 3));
  const ProjectionMatrix P = pinhole(100, 50, 50);
  EXPECT_FALSE(SyntheticPhoto::render(m, m.uvs, m.face_uvs, tex, P, {0, 100, 2}).hasValue());
  EXPECT_FALSE(SyntheticPhoto::render(m, m.uvs, m.face_uvs, tex, P, {100, 100, 9}).hasValue());
  EXPECT_FALSE(SyntheticPhoto::render(m, m.uvs, m.face_uvs, MipPyramid{}, P, {100, 100, 2}).hasValue());
  Triangles short_table = m.face_uvs.topRows(1);
  EXPECT_FALSE(SyntheticPhoto::render(m, m.uvs, short_table, tex, P, {100, 100, 2}).hasValue());
  Triangles bad_index = m.face_uvs;
  bad_index(1, 2) = 4;
  EXPECT_FALSE(SyntheticPhoto::render(m, m.uvs, bad_index, tex, P, {100, 100, 2}).hasValue());
  Mesh behind = m;
  behind.positions(2, 2) = -1;  // crosses the camera plane
  auto r = SyntheticPhoto::render(behind, m.uvs, m.face_uvs, tex, P, {100, 100, 2});
  ASSERT_FALSE(r.hasValue());
  EXPECT_NE(r.status().message().find("behind the camera"), std::string::npos) << r.status().message();
  auto ok = SyntheticPhoto::render(m, m.uvs, m.face_uvs, tex, P, {100, 100, 2});
  ASSERT_TRUE(ok.hasValue()) << ok.status().toString();
  EXPECT_FALSE(ok->visible(SurfacePoint::inFace(7, {1, 0, 0})));  // no such face
  EXPECT_FALSE(ok->visible(SurfacePoint::atVertex(9)));
  EXPECT_TRUE(ok->visible(SurfacePoint::atVertex(0)));
}

TEST(TexelSurfacePoints, EveryTexelOfAFullGridAtlasFindsTheFaceUnderItsCentre) {
  const Mesh g = makeGrid(1.0, 1.0, 7, 5);
  const TexelSurfacePoints t = texelSurfacePoints(64, 48, g.uvs, g.face_uvs);
  for (int j = 0; j < 48; ++j)
    for (int i = 0; i < 64; ++i) {
      const int64_t k = int64_t{j} * 64 + i;
      ASSERT_GE(t.face[k], 0) << i << "," << j;
      Eigen::Vector2d centre = Eigen::Vector2d::Zero();
      for (int c = 0; c < 3; ++c)
        centre += double(t.bary[k][c]) *
                  g.uvs.row(g.face_uvs(t.face[k], c)).transpose().cwiseProduct(Eigen::Vector2d(64, 48));
      // The barycentrics are of the snapped (1/256 texel) corners, stored as float.
      EXPECT_LT((centre - Eigen::Vector2d(i + 0.5, j + 0.5)).norm(), 0.01);
    }
}

}  // namespace
}  // namespace flexi
