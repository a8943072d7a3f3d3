// The D-Buffer's two claims in the paper, on painted atlases (CPU renderer), measured texel by
// texel: each atlas texel's surface point comes from rasterizing the atlas triangles
// (texelSurfacePoints), and "painted" is the atlas alpha (sticker coverage).
//   - Fig. 2/3 (and Fig. 7e/f): a cylinder photographed from its side. T maps its front and its
//     back onto the same image region; with the D-Buffer only the front (what the photo truly
//     shows) is painted, without it both halves are.
//   - Fig. 5: an arm in front of the torso. T maps the arm onto the torso's image region; the
//     constraints are on the torso, so F is smaller there and the torso is painted even where the
//     arm hides it in a real photo, while the arm is not.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include "core/image/mip_pyramid.h"
#include "core/mapping/mapping_solver.h"
#include "core/paint/atlas_painter.h"
#include "core/render/cpu/cpu_renderer.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"

namespace flexi {
namespace {

constexpr double kPi = std::numbers::pi;

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

Image8 paint(const Mesh& model, int width, int height, const MipPyramid& photo, const Mapping& mapping,
             bool use_dbuffer) {
  auto renderer = render::createCpuRenderer();
  const AtlasLayout layout{width, height, &model.uvs, &model.face_uvs};
  // The paper's D-Buffer alone: local culling (issue 5) off, so these are the paper's figures.
  StickerLayerInput sticker{&photo, &mapping, use_dbuffer, {}};
  sticker.local.enabled = false;
  auto result = paintAtlas(*renderer, model, layout, {&sticker, 1});
  EXPECT_TRUE(result.hasValue()) << result.status().toString();
  return result.hasValue() ? std::move(result->atlas) : Image8{};
}

bool painted(const Image8& atlas, int64_t texel) { return !atlas.empty() && atlas.rgba[4 * texel + 3] > 0; }

// ---------------------------------------------------------------------------------------------
// Fig. 2/3: PhotoScene's model cylinder, its tapered and bent photographed object, a synthetic
// photo of it, the affine mapping from the 12 constraints (all on the side facing the camera).
// "Front" texels are those whose surface point the photo truly shows (SyntheticPhoto::visible).

struct CylinderCoverage {
  int64_t front = 0, back = 0, deep_back = 0;                 // deep: more than 110° around the axis from the camera
  int64_t front_with = 0, back_with = 0, deep_back_with = 0;  // painted with the D-Buffer
  int64_t front_without = 0, back_without = 0;                // painted without it
  double frontWith() const { return double(front_with) / front; }
  double backWith() const { return double(back_with) / back; }
  double deepBackWith() const { return double(deep_back_with) / deep_back; }
  double frontWithout() const { return double(front_without) / front; }
  double backWithout() const { return double(back_without) / back; }
};

CylinderCoverage paintPhotographedCylinder(const PhotoSceneOptions& options) {
  const PhotoScene s = makePhotoScene(options);
  constexpr int W = 1024, H = 512;
  CylinderCoverage c;
  auto photo = SyntheticPhoto::render(s.object, s.model.uvs, s.model.face_uvs,
                                      MipPyramid::build(makeProceduralTexture({.width = W, .height = H})), s.camera,
                                      {s.image_width, s.image_height, 2});
  EXPECT_TRUE(photo.hasValue()) << photo.status().toString();
  if (!photo.hasValue()) return c;
  const MipPyramid pyramid = MipPyramid::build(photo->image());
  auto mapping = computeMapping(s.model, s.constraints, MappingMode::kAffine);
  EXPECT_TRUE(mapping.hasValue()) << mapping.status().toString();
  if (!mapping.hasValue()) return c;
  const Image8 with = paint(s.model, W, H, pyramid, *mapping, true);
  const Image8 without = paint(s.model, W, H, pyramid, *mapping, false);
  const TexelSurfacePoints texels = texelSurfacePoints(W, H, s.model.uvs, s.model.face_uvs);
  // PhotoScene's camera azimuth around the axis (its centre is at (d, 0.35 d, elevation)); the
  // side's angle is 2π u.
  const double azimuth = std::atan2(0.35, 1.0);
  for (int64_t k = 0; k < int64_t{W} * H; ++k) {
    if (texels.face[k] < 0) continue;
    if (photo->visible(texels.at(k))) {
      ++c.front;
      c.front_with += painted(with, k);
      c.front_without += painted(without, k);
    } else {
      ++c.back;
      c.back_with += painted(with, k);
      c.back_without += painted(without, k);
      const double angle = std::remainder(2 * kPi * ((k % W) + 0.5) / W - azimuth, 2 * kPi);
      if (std::abs(angle) > 110.0 * kPi / 180) {
        ++c.deep_back;
        c.deep_back_with += painted(with, k);
      }
    }
  }
  return c;
}

void report(const char* name, const CylinderCoverage& c, double seconds) {
  std::printf(
      "%s: %lld front / %lld back texels; D-Buffer on: front %.4f back %.4f (beyond 110°: %.4f) painted; "
      "off: front %.4f back %.4f; %.2f s\n",
      name, static_cast<long long>(c.front), static_cast<long long>(c.back), c.frontWith(), c.backWith(),
      c.deepBackWith(), c.frontWithout(), c.backWithout(), seconds);
  const std::string n(name);
  ::testing::Test::RecordProperty(n + "_front_painted", std::to_string(c.frontWith()));
  ::testing::Test::RecordProperty(n + "_back_painted", std::to_string(c.backWith()));
  ::testing::Test::RecordProperty(n + "_deep_back_painted", std::to_string(c.deepBackWith()));
  ::testing::Test::RecordProperty(n + "_front_painted_no_dbuffer", std::to_string(c.frontWithout()));
  ::testing::Test::RecordProperty(n + "_back_painted_no_dbuffer", std::to_string(c.backWithout()));
}

TEST(DBufferScenes, OnlyTheFrontOfACylinderPhotographedFromAfarIsPainted) {
  // The paper's setting: weak perspective (camera 20 units from the axis, the object's radius
  // 0.85 to 1.35: depth range about a tenth of the distance). Two effects leave slivers along the
  // silhouettes, together a few percent of each half:
  //   - the D-Buffer cannot separate front and back where T folds the surface over (at the
  //     mapped silhouette both sides land on the same pixels with nearly the same F, and there
  //     the visible faces' F gradient, hence the slack, is large);
  //   - the true silhouette lies at acos(r / d) ≈ 86° from the view direction, T's fold near 90°.
  // Beyond 110° from the view direction only atlas row 0 is ever painted: the back of the top rim,
  // which T maps just above the front's top edge, where only the cap competes.
  // Measured: front 0.9857, back 0.0277 (beyond 110°: 0.0015) painted with the D-Buffer; 1 and 1
  // without.
  const auto t0 = std::chrono::steady_clock::now();
  PhotoSceneOptions o;
  o.camera_distance = 20.0;
  o.focal_px = 1100.0 * 20.0 / 5.0;  // same image size as the default scene
  const CylinderCoverage c = paintPhotographedCylinder(o);
  report("cylinder_far", c, secondsSince(t0));
  ASSERT_GT(c.front, 200000);  // about half of the 1024 x 512 atlas
  EXPECT_GE(c.frontWith(), 0.97);
  EXPECT_LE(c.backWith(), 0.035);
  EXPECT_LE(c.deepBackWith(), 0.0025);
  // Without the D-Buffer T alone decides, and it maps the back over the front, inside the photo.
  EXPECT_GE(c.frontWithout(), 0.99);
  EXPECT_GE(c.backWithout(), 0.99);
}

TEST(DBufferScenes, UnderStrongPerspectiveOnlyASliverOfTheBackIsPainted) {
  // PhotoScene's default: the camera 5 units from the axis of an object of radius up to 1.35, so
  // the true silhouette is at acos(r / d) ≈ 75-81° from the view direction while the affine T
  // still folds near 90°: the band between is hidden in the photo but in front under T, and the
  // D-Buffer (which only knows T and F) paints it. Nothing deeper in the back is painted
  // (beyond 110°, as above, only the rim's row).
  // Measured: front 0.9999, back 0.0901 (beyond 110°: 0.0012, atlas row 0 as above) painted with
  // the D-Buffer.
  const auto t0 = std::chrono::steady_clock::now();
  const CylinderCoverage c = paintPhotographedCylinder({});
  report("cylinder_near", c, secondsSince(t0));
  ASSERT_GT(c.front, 200000);
  EXPECT_GE(c.frontWith(), 0.995);
  EXPECT_LE(c.backWith(), 0.11);
  EXPECT_LE(c.deepBackWith(), 0.0025);
  EXPECT_GE(c.backWithout(), 0.99);
}

// ---------------------------------------------------------------------------------------------
// Fig. 5: one tube bent into a hairpin: the torso (radius 1) rises along z from z = 0 to 3,
// narrows to radius 0.4 over its top 1.2 units (the shoulder), bends over the top in a half circle
// of radius 1 and comes down again as the arm (radius 0.4, axis at x = 2) in front of the torso,
// to z = 0.8. The camera looks at the torso from +x, so the arm hides a vertical strip of it.
// Geodesically the arm is far from the torso's front (the way round leads over the shoulder).

struct HairpinOptions {
  double height = 3.0;  // torso top (start of the bend)
  double torso_radius = 1.0;
  double shoulder = 1.2;  // length over which the torso narrows to the arm radius
  double arm_radius = 0.4;
  double bend_radius = 1.0;  // the arm axis is at x = 2 bend_radius
  double arm_length = 2.2;   // arm from z = height down to height - arm_length
  int segments = 72;         // around the tube
  int torso_stacks = 60, bend_stacks = 40, arm_stacks = 44;
};

struct Hairpin {
  Mesh mesh;
  // Per vertex: 0 torso (straight part, full radius), 1 shoulder and bend, 2 arm (straight part).
  std::vector<int> part;
  std::vector<double> axis_z;  // height of the vertex's ring centre
  std::vector<double> angle;   // around the tube; 0 = the side facing the hairpin's inside
                               // (torso: towards the arm and the camera; arm: towards the torso)
};

Hairpin makeHairpin(const HairpinOptions& o) {
  const double straight = o.height - o.shoulder;
  const double bend_len = kPi * o.bend_radius;
  const int rings = o.torso_stacks + o.bend_stacks + o.arm_stacks + 1;
  Hairpin h;
  const int cols = o.segments + 1;  // the last column duplicates the first (UV seam)
  h.mesh.positions.resize(int64_t{rings} * cols, 3);
  h.mesh.uvs.resize(int64_t{rings} * cols, 2);
  const double total = o.height + bend_len + o.arm_length;
  for (int r = 0; r < rings; ++r) {
    // Arc length s along the axis, its centre c, tangent t, and n = y x t (towards the inside).
    double s;
    int part;
    Eigen::Vector3d c, t;
    if (r <= o.torso_stacks) {
      s = o.height * r / o.torso_stacks;
      c = {0, 0, s};
      t = {0, 0, 1};
      part = s <= straight ? 0 : 1;
    } else if (r <= o.torso_stacks + o.bend_stacks) {
      const double phi = kPi * (r - o.torso_stacks) / o.bend_stacks;  // 0 .. π over the top
      s = o.height + o.bend_radius * phi;
      c = {o.bend_radius - o.bend_radius * std::cos(phi), 0, o.height + o.bend_radius * std::sin(phi)};
      t = {std::sin(phi), 0, std::cos(phi)};
      part = 1;
    } else {
      const double d = o.arm_length * (r - o.torso_stacks - o.bend_stacks) / o.arm_stacks;
      s = o.height + bend_len + d;
      c = {2 * o.bend_radius, 0, o.height - d};
      t = {0, 0, -1};
      part = 2;
    }
    const Eigen::Vector3d n = Eigen::Vector3d::UnitY().cross(t);
    double radius = o.arm_radius;
    if (s < straight) {
      radius = o.torso_radius;
    } else if (s < o.height) {
      const double x = (s - straight) / o.shoulder, smooth = x * x * (3 - 2 * x);
      radius = o.torso_radius + (o.arm_radius - o.torso_radius) * smooth;
    }
    for (int i = 0; i < cols; ++i) {
      const double a = 2 * kPi * (i % o.segments) / o.segments;
      const int64_t v = int64_t{r} * cols + i;
      h.mesh.positions.row(v) = (c + radius * (std::cos(a) * n + std::sin(a) * Eigen::Vector3d::UnitY())).transpose();
      h.mesh.uvs.row(v) << double(i) / o.segments, 1.0 - s / total;
      h.part.push_back(part);
      h.axis_z.push_back(c.z());
      h.angle.push_back(a <= kPi ? a : a - 2 * kPi);
    }
  }
  // Frame (n, y, t) is right-handed, so (i, r), (i+1, r), (i+1, r+1) is counter-clockwise seen
  // from outside, as in makeCylinder.
  h.mesh.faces.resize(int64_t{rings - 1} * o.segments * 2, 3);
  int64_t f = 0;
  for (int r = 0; r + 1 < rings; ++r)
    for (int i = 0; i < o.segments; ++i) {
      const int32_t a = r * cols + i, b = a + 1, c = a + cols + 1, d = a + cols;
      h.mesh.faces.row(f++) << a, b, c;
      h.mesh.faces.row(f++) << a, c, d;
    }
  h.mesh.face_uvs = h.mesh.faces;
  return h;
}

TEST(DBufferScenes, TheTorsoBehindTheArmIsPaintedAndTheArmIsNot) {
  const auto t0 = std::chrono::steady_clock::now();
  const HairpinOptions o;
  const Hairpin h = makeHairpin(o);
  ASSERT_TRUE(validateMesh(h.mesh).isOk());
  // Pinhole camera on +x, 12 units from the torso axis at mid-torso height, looking along -x.
  const double f = 1400, dist = 12, zc = 1.6;
  constexpr int kImage = 1024;
  // Right = +y, down = -z, w = dist - x: x_img = f y / w + 512, y_img = -f (z - zc) / w + 512.
  ProjectionMatrix P;
  P << -0.5 * kImage, f, 0, 0.5 * kImage * dist,           //
      -0.5 * kImage, 0, -f, f * zc + 0.5 * kImage * dist,  //
      -1, 0, 0, dist;
  auto project = [&](int32_t v) {
    const Eigen::Vector3d q = P * h.mesh.positions.row(v).transpose().homogeneous();
    return Eigen::Vector2d(q.head<2>() / q.z());
  };
  // Seven constraints on the torso's front (angle 0 faces the camera), as in the paper's figure:
  // rows at z = 0.5, 1.1, 1.7 (below the shoulder), angles ±50° and 0, ±25°, ±50°. Several of
  // them lie behind the arm in a real photo.
  const int cols = o.segments + 1;
  auto torsoVertex = [&](double z, double degrees) {
    const int r = static_cast<int>(std::lround(z / o.height * o.torso_stacks));
    const int i = (static_cast<int>(std::lround(degrees / 360.0 * o.segments)) + o.segments) % o.segments;
    return static_cast<int32_t>(r * cols + i);
  };
  std::vector<Constraint> cs;
  for (auto [z, a] :
       {std::pair{0.5, -50.0}, {0.5, 0.0}, {0.5, 50.0}, {1.1, -25.0}, {1.1, 25.0}, {1.7, -50.0}, {1.7, 50.0}}) {
    const int32_t v = torsoVertex(z, a);
    cs.push_back({SurfacePoint::atVertex(v), project(v)});
  }
  auto mapping = computeMapping(h.mesh, cs, MappingMode::kAffine);
  ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
  ASSERT_EQ(mapping->stats.unreachable_vertices, 0) << "the arm must be reachable: one connected tube";
  // The photo: the hairpin itself carrying a texture (its colours do not matter here, only the
  // true depth test of the model under the camera, which says what a real photo would hide).
  constexpr int W = 512, H = 512;
  auto photo = SyntheticPhoto::render(h.mesh, h.mesh.uvs, h.mesh.face_uvs,
                                      MipPyramid::build(makeProceduralTexture({.width = W, .height = H})), P,
                                      {kImage, kImage, 2});
  ASSERT_TRUE(photo.hasValue()) << photo.status().toString();
  const MipPyramid pyramid = MipPyramid::build(photo->image());
  const Image8 with = paint(h.mesh, W, H, pyramid, *mapping, true);
  const Image8 without = paint(h.mesh, W, H, pyramid, *mapping, false);
  const TexelSurfacePoints texels = texelSurfacePoints(W, H, h.mesh.uvs, h.mesh.face_uvs);

  struct Count {
    int64_t n = 0, with = 0, without = 0;
    void add(const Image8& a, const Image8& b, int64_t k) {
      ++n;
      with += painted(a, k);
      without += painted(b, k);
    }
    double fracWith() const { return n ? double(with) / n : 0; }
    double fracWithout() const { return n ? double(without) / n : 0; }
  };
  // Per texel: the part of its face's corners, and its ring height and angle interpolated (no face
  // straddles the angle seam: the seam column is duplicated).
  Count torso_near, torso_hidden, arm_far, arm_near;
  for (int64_t k = 0; k < int64_t{W} * H; ++k) {
    const int32_t face = texels.face[k];
    if (face < 0) continue;
    double z = 0, a = 0;
    int part_min = 2, part_max = 0;
    for (int c = 0; c < 3; ++c) {
      const int32_t v = h.mesh.faces(face, c);
      z += texels.bary[k][c] * h.axis_z[v];
      a += texels.bary[k][c] * (h.mesh.uvs(v, 0) * 2 * kPi);
      part_min = std::min(part_min, h.part[v]);
      part_max = std::max(part_max, h.part[v]);
    }
    if (a > kPi) a -= 2 * kPi;
    const double deg = a * 180 / kPi;
    if (part_max == 0 && z >= 0.5 && z <= 1.7 && std::abs(deg) <= 50) {
      // The torso's front around the constraints.
      torso_near.add(with, without, k);
      if (!photo->visible(texels.at(k))) torso_hidden.add(with, without, k);
    }
    // The arm where it hangs in front of the full-radius torso (below the shoulder): the side
    // facing the torso (angle 0, away from the camera) and the side facing the camera.
    if (part_min == 2 && z <= o.height - o.shoulder) {
      if (std::abs(deg) <= 60) arm_far.add(with, without, k);
      if (std::abs(deg) >= 120) arm_near.add(with, without, k);
    }
  }
  std::printf(
      "hairpin: torso near constraints %lld texels, painted %.4f (no D-Buffer %.4f); of them hidden by the "
      "arm in a true photo %lld, painted %.4f\n",
      static_cast<long long>(torso_near.n), torso_near.fracWith(), torso_near.fracWithout(),
      static_cast<long long>(torso_hidden.n), torso_hidden.fracWith());
  std::printf(
      "hairpin: arm far side %lld texels, painted %.4f (no D-Buffer %.4f); arm near side %lld, painted %.4f "
      "(no D-Buffer %.4f); %.2f s\n",
      static_cast<long long>(arm_far.n), arm_far.fracWith(), arm_far.fracWithout(), static_cast<long long>(arm_near.n),
      arm_near.fracWith(), arm_near.fracWithout(), secondsSince(t0));
  RecordProperty("torso_near_painted", std::to_string(torso_near.fracWith()));
  RecordProperty("torso_hidden_painted", std::to_string(torso_hidden.fracWith()));
  RecordProperty("arm_far_painted", std::to_string(arm_far.fracWith()));
  RecordProperty("arm_near_painted", std::to_string(arm_near.fracWith()));
  RecordProperty("arm_far_painted_no_dbuffer", std::to_string(arm_far.fracWithout()));

  ASSERT_GT(torso_near.n, 5000);
  ASSERT_GT(arm_far.n, 500);
  // The scene does what Fig. 5 needs: a real photo hides a good part of that torso behind the arm.
  EXPECT_GT(torso_hidden.n, torso_near.n / 5);
  // D-Buffer: the torso around the constraints is painted, including where the arm hides it...
  EXPECT_GE(torso_near.fracWith(), 0.99);
  EXPECT_GE(torso_hidden.fracWith(), 0.99);
  // ...and the arm in front of it is not, on its far side nor on its near side.
  EXPECT_LE(arm_far.fracWith(), 0.01);
  EXPECT_LE(arm_near.fracWith(), 0.02);
  // Without the D-Buffer T alone decides, and it maps the arm inside the photo: painted too.
  EXPECT_GE(arm_far.fracWithout(), 0.95);
  EXPECT_GE(arm_near.fracWithout(), 0.95);
}

}  // namespace
}  // namespace flexi
