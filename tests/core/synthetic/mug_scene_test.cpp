// The demo's photographed mug (paper Fig. 12): the model and the photographed object share
// topology and vertex order, the body is one closed, outward-oriented surface, the constraints sit
// on the printed side facing the camera, the print carries real text, and affine MLS from 8
// constraints maps the printed side to within a few pixels of the truth.

#include "core/synthetic/mug_scene.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <numeric>

#include "core/image/image_convert.h"
#include "core/mapping/mapping_solver.h"
#include "core/mesh/weld.h"
#include "core/synthetic/procedural_texture.h"
#include "core/synthetic/text_raster.h"

namespace flexi {
namespace {

constexpr double kPi = std::numbers::pi;

const PhotoScene& scene() {
  static const PhotoScene s = makeMugScene();
  return s;
}

Eigen::Vector3d eyeOf(const PhotoScene& s) { return -s.camera.leftCols<3>().fullPivLu().solve(s.camera.col(3)); }

// Number of connected components of the position-welded face graph.
int components(const Mesh& m) {
  const WeldedMesh w = weldByPosition(m);
  std::vector<int32_t> parent(static_cast<size_t>(w.numVertices()));
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int32_t v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  for (int32_t f = 0; f < w.numFaces(); ++f)
    for (int k = 1; k < 3; ++k) parent[find(w.faces(f, k))] = find(w.faces(f, 0));
  int n = 0;
  for (int32_t v = 0; v < w.numVertices(); ++v) n += find(v) == v;
  return n;
}

TEST(MugScene, MeshesAreValidWithOneTopologyAndAnAtlasLayout) {
  const PhotoScene& s = scene();
  const MugLayout layout = mugLayout();
  ASSERT_TRUE(validateMesh(s.model).isOk());
  ASSERT_TRUE(validateMesh(s.object).isOk());
  EXPECT_EQ(s.model.numVertices(), layout.handle.first + layout.handle.count);
  EXPECT_EQ(s.object.numVertices(), s.model.numVertices());
  EXPECT_TRUE((s.object.faces.array() == s.model.faces.array()).all()) << "same faces, same vertex order";
  EXPECT_LE(s.model.numFaces(), 30000) << "the server should set it up in about a second";
  std::printf("mug: %d vertices, %d faces\n", s.model.numVertices(), s.model.numFaces());
  for (const Mesh* m : {&s.model, &s.object}) {
    EXPECT_TRUE(m->positions.allFinite());
    double min_area = INFINITY;
    for (int32_t f = 0; f < m->numFaces(); ++f) {
      const Eigen::RowVector3d a = m->positions.row(m->faces(f, 0));
      const Eigen::RowVector3d ab = m->positions.row(m->faces(f, 1)) - a, ac = m->positions.row(m->faces(f, 2)) - a;
      min_area = std::min(min_area, 0.5 * ab.cross(ac).norm());
    }
    EXPECT_GT(min_area, 1e-6) << "degenerate face";
    // The body welds into one surface (parts share bit-identical rings); the handle is its own.
    EXPECT_EQ(components(*m), 2);
  }
  // UVs: all in [0, 1], the model's own atlas.
  ASSERT_TRUE(s.model.hasUVs());
  EXPECT_GE(s.model.uvs.minCoeff(), 0.0);
  EXPECT_LE(s.model.uvs.maxCoeff(), 1.0);
  const MugUvLayout uv = mugUvLayout();
  for (int32_t v = layout.outer_wall.first; v < layout.outer_wall.first + layout.outer_wall.count; ++v) {
    EXPECT_GE(s.model.uvs(v, 0), uv.print.u0);
    EXPECT_LE(s.model.uvs(v, 0), uv.print.u1);
    EXPECT_GE(s.model.uvs(v, 1), uv.print.v0);
    EXPECT_LE(s.model.uvs(v, 1), uv.print.v1);
  }
}

TEST(MugScene, SurfacesFaceOutwards) {
  // Body (walls, rim, bottoms) is closed: its signed volume (divergence theorem) is the volume of
  // the ceramic, positive when every face is counter-clockwise from outside. The model is a
  // straight mug: π (R² h - r² (h - bottom)), less the 128-gon's 0.04 %.
  const PhotoScene& s = scene();
  const MugLayout layout = mugLayout();
  const MugShape m = MugSceneOptions{}.model;
  double volume = 0;
  for (int32_t f = 0; f < s.model.numFaces(); ++f) {
    if (layout.handle.contains(s.model.faces(f, 0))) continue;
    const Eigen::Vector3d a = s.model.positions.row(s.model.faces(f, 0)),
                          b = s.model.positions.row(s.model.faces(f, 1)),
                          c = s.model.positions.row(s.model.faces(f, 2));
    volume += a.dot(b.cross(c)) / 6.0;
  }
  const double r = m.radius_bottom - m.wall;
  const double expected = kPi * (m.radius_bottom * m.radius_bottom * m.height - r * r * (m.height - m.bottom)) *
                          std::sin(2 * kPi / 128) * 128 / (2 * kPi);
  EXPECT_NEAR(volume, expected, 1e-6 * expected);
  // Handle: every face's normal points away from the centre of its tube ring.
  const MugSceneOptions o;
  const int sides = o.handle_sides;
  int inward = 0;
  for (int32_t f = 0; f < s.model.numFaces(); ++f) {
    const int32_t v0 = s.model.faces(f, 0);
    if (!layout.handle.contains(v0)) continue;
    const int32_t ring = layout.handle.first + (v0 - layout.handle.first) / (sides + 1) * (sides + 1);
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    for (int k = 0; k < sides; ++k) centre += s.model.positions.row(ring + k).transpose() / sides;
    const Eigen::Vector3d a = s.model.positions.row(v0), b = s.model.positions.row(s.model.faces(f, 1)),
                          c = s.model.positions.row(s.model.faces(f, 2));
    inward += (b - a).cross(c - a).dot((a + b + c) / 3 - centre) <= 0;
  }
  EXPECT_EQ(inward, 0);
}

TEST(MugScene, ConstraintsAreOnThePrintedSideFacingTheCamera) {
  const PhotoScene& s = scene();
  const MugLayout layout = mugLayout();
  ASSERT_EQ(static_cast<int>(s.constraints.size()), 8);
  const Eigen::Vector3d eye = eyeOf(s);
  const double camera_azimuth = std::atan2(eye.y(), eye.x());
  for (const Constraint& c : s.constraints) {
    const int32_t v = c.mesh.vertex;
    EXPECT_TRUE(layout.outer_wall.contains(v)) << v;
    EXPECT_TRUE(s.visible[v]) << "constraint on a hidden vertex " << v;
    EXPECT_EQ(c.image, s.truth.row(v).transpose());
    EXPECT_GT(c.image.x(), 0);
    EXPECT_LT(c.image.x(), s.image_width);
    EXPECT_GT(c.image.y(), 0);
    EXPECT_LT(c.image.y(), s.image_height);
    const Eigen::Vector3d p = s.object.positions.row(v);
    const double off = std::remainder(std::atan2(p.y(), p.x()) - camera_azimuth, 2 * kPi);
    EXPECT_LT(std::abs(off), 61.0 * kPi / 180.0) << "vertex " << v << " is not on the side facing the camera";
  }
  // The whole mug is in the picture, and the print's back (the seam, u = 0) is hidden.
  for (Eigen::Index v = 0; v < s.truth.rows(); ++v) {
    ASSERT_GT(s.truth(v, 0), 0);
    ASSERT_LT(s.truth(v, 0), s.image_width);
    ASSERT_GT(s.truth(v, 1), 0);
    ASSERT_LT(s.truth(v, 1), s.image_height);
  }
  EXPECT_FALSE(s.visible[layout.outer_wall.first + 24 * (MugSceneOptions{}.segments + 1)]);
  int visible_handle = 0, visible_outer = 0;
  for (int32_t v = 0; v < s.model.numVertices(); ++v) {
    visible_handle += s.visible[v] && layout.handle.contains(v);
    visible_outer += s.visible[v] && layout.outer_wall.contains(v);
  }
  EXPECT_GT(visible_outer, layout.outer_wall.count / 3);
  EXPECT_LT(visible_outer, 2 * layout.outer_wall.count / 3);
  EXPECT_GT(visible_handle, 0) << "the handle should show beside the body";
}

TEST(MugTexture, TheStrokeFontDrawsALetterWhereItSays) {
  // "F" at cap height 40 (stroke 0.16 x 40 = 6.4 texels): strokes 10 + 6 + 5 font units = 84
  // texels of skeleton, so about 84 x 6.4 + the round caps' π 3.2² per stroke end beyond the
  // joins. Its ink stays in its box, stroke half-width and ramp included.
  CoverageMask mask(200, 100);
  TextStyle style;
  drawText(mask, "F", 50, 70, style);
  const double ink = mask.sum(0, 0, 200, 100);
  EXPECT_GT(ink, 84 * 6.4);
  EXPECT_LT(ink, 84 * 6.4 + 6 * kPi * 3.2 * 3.2);
  EXPECT_NEAR(mask.sum(50 - 5, 70 - 40 - 5, 50 + 24 + 5, 70 + 5), ink, 1e-9);
  EXPECT_GT(mask.at(50, 50), 0.99f);  // the stem
  EXPECT_LT(mask.at(65, 40), 0.01f);  // between the arms
  EXPECT_GT(mask.at(60, 30), 0.99f);  // the top arm
  EXPECT_NEAR(textWidth("FlexiStickers", style),
              4.0 * (6 + 0 + 6.2 + 6 + 0 + 6.6 + 4.2 + 0 + 5.8 + 5.6 + 6.2 + 4.4 + 5.4) + 12 * 0.31 * 40, 1e-9);
}

TEST(MugTexture, ThePrintCarriesTheTextInkWhereTheTextIs) {
  // Navy ink (sRGB 24, 34, 82) of line 1 lies only inside its box, and there is plenty of it.
  const MugTextureOptions o = mugTextureOptions();
  const LinearImage tex = makeMugTexture(o);
  ASSERT_EQ(tex.width, 2048);
  const double bh = (o.print_v1 - o.print_v0) * tex.height;
  TextStyle big;
  big.cap_height = o.line1_cap * bh;
  big.stroke_width = 0.17;
  big.tracking = 0.1;
  const double w = textWidth(o.line1, big), cx = o.text_center_u * tex.width,
               base = o.print_v0 * tex.height + 0.63 * bh;
  const double pad = big.stroke_width * big.cap_height;
  const int x0 = static_cast<int>(cx - 0.5 * w - pad), x1 = static_cast<int>(cx + 0.5 * w + pad);
  const int y0 = static_cast<int>(base - big.cap_height - pad),
            y1 = static_cast<int>(base + 0.35 * big.cap_height + pad);
  const Image8 img = toImage8(tex);
  int inside = 0, outside = 0;
  for (int j = 0; j < img.height; ++j)
    for (int i = 0; i < img.width; ++i) {
      const uint8_t* p = img.pixel(i, j);
      const bool navy = std::abs(p[0] - 24) < 12 && std::abs(p[1] - 34) < 12 && std::abs(p[2] - 82) < 12;
      if (!navy) continue;
      (i >= x0 && i <= x1 && j >= y0 && j <= y1 ? inside : outside) += 1;
    }
  std::printf("line 1: %dx%d texels, %d navy texels (%.1f %%)\n", x1 - x0, y1 - y0, inside,
              100.0 * inside / ((x1 - x0) * (y1 - y0)));
  EXPECT_GT(inside, 0.12 * (x1 - x0) * (y1 - y0));
  EXPECT_EQ(outside, 0);
  // Outside the print: the plain teal glaze (sRGB 0, 122, 135).
  const uint8_t* inner = img.pixel(tex.width / 2, static_cast<int>(0.6 * tex.height));
  EXPECT_EQ(inner[0], 0);
  EXPECT_EQ(inner[1], 122);
  EXPECT_EQ(inner[2], 135);
}

TEST(MugScene, AffineMlsMapsThePrintedSideWithinAFewPixels) {
  const PhotoScene& s = scene();
  const MugLayout layout = mugLayout();
  auto solver = MappingSolver::create(s.model);
  ASSERT_TRUE(solver.hasValue()) << solver.status().toString();
  ASSERT_TRUE(solver->setConstraints(s.constraints).isOk());
  std::printf("mode                mean px   max px   (visible outer wall of a %dx%d photo)\n", s.image_width,
              s.image_height);
  double err[4];
  int k = 0;
  for (MappingMode mode :
       {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine, MappingMode::kGlobalPerspective}) {
    auto m = solver->solve(mode);
    ASSERT_TRUE(m.hasValue()) << m.status().toString();
    double mean = 0, max = 0;
    int n = 0;
    for (int32_t v = layout.outer_wall.first; v < layout.outer_wall.first + layout.outer_wall.count; ++v) {
      if (!s.visible[v]) continue;
      const double d = ((*m)->image.row(v) - s.truth.row(v)).norm();
      mean += d;
      max = std::max(max, d);
      ++n;
    }
    mean /= n;
    std::printf("%-18s %8.2f %8.2f\n", toString(mode), mean, max);
    if (mode == MappingMode::kAffine) {
      EXPECT_LT(max, 45.0);
    }
    err[k++] = mean;
  }
  // Measured (defaults, 8 constraints): affine 9.8 mean / 36 max px, similarity 14.2 / 79, global
  // affine 18.5 / 69, global perspective 5.0 / 20.5 (the object differs from the model mostly by
  // scalings, which one pinhole camera absorbs; what is left for a local weak-perspective camera is
  // the strong perspective over ~60° of arc between constraints). 9.8 px is a fifth of the
  // photo's ~50 px capitals and the error is smooth (neighbouring texels move together, worst at
  // the silhouettes beyond the outer constraints), so the painted text stays straight and legible.
  // Bounds: the measurement plus ~20 % for solver and platform differences, and well under the
  // global affine camera that the local cameras improve on.
  EXPECT_LT(err[0], 12.0);
  EXPECT_LT(err[0], 0.6 * err[2]) << "affine MLS should clearly beat one global affine camera";
}

}  // namespace
}  // namespace flexi
