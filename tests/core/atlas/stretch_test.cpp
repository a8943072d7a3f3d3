#include "core/atlas/stretch.h"

#include <gtest/gtest.h>

#include <cmath>

#include "core/mesh/primitives.h"

namespace flexi {
namespace {

// The grid's own (x, y) as texture coordinates, transformed by `f`.
template <class F>
TexCoords mapped(const Mesh& g, F f) {
  TexCoords uv(g.positions.rows(), 2);
  for (Eigen::Index v = 0; v < g.positions.rows(); ++v) uv.row(v) = f(g.positions(v, 0), g.positions(v, 1));
  return uv;
}

TEST(Stretch, IsometryAndUniformScaleAreOne) {
  const Mesh g = makeGrid(2.0, 1.0, 6, 3);
  for (double scale : {1.0, 3.0, 1e-3}) {
    const TexCoords uv = mapped(g, [&](double x, double y) { return Eigen::RowVector2d(scale * x, scale * y); });
    const StretchMetrics s = textureStretch(g.positions, g.faces, uv, g.faces);
    EXPECT_NEAR(s.l2, 1.0, 1e-12) << scale;
    EXPECT_NEAR(s.linf, 1.0, 1e-12) << scale;
    EXPECT_EQ(s.faces, g.numFaces());
  }
}

TEST(Stretch, AnisotropicScaleMatchesTheSingularValues) {
  // u = 2x, v = y: the texture-to-surface Jacobian has singular values 1 (along v) and 1/2 (along
  // u). L2 = sqrt((1 + 1/4) / 2), L∞ = 1, both times sqrt(texture area / surface area) = sqrt(2).
  const Mesh g = makeGrid(1.0, 1.0, 4, 4);
  const TexCoords uv = mapped(g, [](double x, double y) { return Eigen::RowVector2d(2.0 * x, y); });
  const StretchMetrics s = textureStretch(g.positions, g.faces, uv, g.faces);
  EXPECT_NEAR(s.l2, std::sqrt(1.25 / 2.0) * std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(s.linf, std::sqrt(2.0), 1e-12);
  // The same through the (u_scale, v_scale) arguments, and undone by them.
  const TexCoords unit = mapped(g, [](double x, double y) { return Eigen::RowVector2d(x, y); });
  EXPECT_NEAR(textureStretch(g.positions, g.faces, unit, g.faces, 2.0, 1.0).l2, s.l2, 1e-12);
  EXPECT_NEAR(textureStretch(g.positions, g.faces, uv, g.faces, 0.5, 1.0).l2, 1.0, 1e-12);
  // Mirroring changes nothing.
  EXPECT_NEAR(textureStretch(g.positions, g.faces, unit, g.faces, -1.0, 1.0).l2, 1.0, 1e-12);
}

TEST(Stretch, SkipsExcludedAndAreaLessFaces) {
  const Mesh g = makeGrid(1.0, 1.0, 2, 1);  // 4 faces
  TexCoords uv = mapped(g, [](double x, double y) { return Eigen::RowVector2d(x, y); });
  Triangles face_uvs = g.faces;
  face_uvs.row(0).setConstant(0);  // collapsed in texture space: skipped
  std::vector<uint8_t> exclude{0, 1, 0, 0};
  const StretchMetrics s = textureStretch(g.positions, g.faces, uv, face_uvs, 1.0, 1.0, &exclude);
  EXPECT_EQ(s.faces, 2);
  EXPECT_NEAR(s.l2, 1.0, 1e-12);
  exclude = {1, 1, 1, 1};
  const StretchMetrics none = textureStretch(g.positions, g.faces, uv, face_uvs, 1.0, 1.0, &exclude);
  EXPECT_EQ(none.faces, 0);
  EXPECT_EQ(none.l2, 1.0);
}

}  // namespace
}  // namespace flexi
