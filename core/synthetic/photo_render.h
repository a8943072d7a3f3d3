#pragma once
// Synthetic photographs of a textured object, with ground truth, for the painting tests and
// benchmarks (issue 3 "Proof"). The photographed object (e.g. PhotoScene::object) carries a known
// texture through per-corner UVs (the model's atlas UVs: same vertex order, same faces); a pinhole
// camera photographs it with a z-buffer on the true camera depth. Besides the photo the renderer
// keeps its depth buffer, so that whether an object surface point is truly visible in the photo
// can be asked afterwards: the ground truth the D-Buffer's guess is measured against.
//
//   SyntheticPhoto photo = *SyntheticPhoto::render(scene.object, scene.model.uvs, scene.model.face_uvs,
//                                                  MipPyramid::build(texture), scene.camera, {1280, 960});
//   MipPyramid pyramid = MipPyramid::build(photo.image());      // the sticker's source image
//   bool seen = photo.visible(SurfacePoint::inFace(f, bary));    // is that object point in the photo?
//
// Conventions are the engine's (core/image/image.h, core/mapping/constraint.h): image positions in
// pixels, x right, y down, pixel (i, j) covers [i, i+1) x [j, j+1); UVs glTF-style, (0, 0) the
// top-left of the texture, v down, texel position = (u * width, v * height).
//
// Rendering. Every pixel holds supersample x supersample samples on a regular grid (sample (a, b)
// of pixel (i, j) at (i + (a + 0.5) / s, j + (b + 0.5) / s)), box-filtered: edges are
// anti-aliased. Triangles are rasterized at sample resolution by core/raster/triangle_raster.h (its
// centre and top-left conventions). Depth test on the camera depth w of q ~ P [p; 1]: the nearest
// surface wins, ties to the lower face index; both faces of a triangle are drawn (no culling). The
// UV at a sample is interpolated perspective-correctly (the screen-space barycentrics weighted by
// 1 / w), and the texture is sampled trilinearly (MipPyramid::sample) at the level of detail of the
// sample's UV footprint, the perspective derivative of UV at the sample (OpenGL's isotropic rule).
// Samples no triangle covers take the background colour. The photo is opaque wherever the texture
// and background are.
//
// Not thread-safe to render into; a finished SyntheticPhoto may be queried from several threads.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/common/status.h"
#include "core/image/image.h"
#include "core/image/mip_pyramid.h"
#include "core/mapping/global_perspective.h"
#include "core/mesh/mesh.h"
#include "core/mesh/surface_point.h"

namespace flexi {

struct PhotoRenderOptions {
  int width = 0, height = 0;  // photo size in pixels (required; 1..16384 per side)
  int supersample = 2;        // samples per pixel side (1..8): supersample² box-filtered samples per pixel
  Eigen::Vector4f background{0.0f, 0.6038f, 0.0331f, 1.0f};  // linear straight RGBA where no surface is
                                                             // hit: sRGB (0, 204, 51), a green the
                                                             // procedural texture never contains
  // Simple diffuse shading, off by default: with a non-zero light direction every sample's texture
  // colour is scaled by ambient + (1 - ambient) max(0, n · l), with l the unit light direction and n
  // the unit normal interpolated (perspective-correctly) from area-weighted vertex normals over the
  // object's faces as indexed (not welded: vertices split at a crease keep it sharp), turned to face
  // the camera (two-sided lighting).
  Eigen::Vector3d light_direction = Eigen::Vector3d::Zero();  // towards the light, object coordinates
  float ambient = 0.35f;                                      // light reaching unlit surfaces, 0..1
};

class SyntheticPhoto {
 public:
  /// Photographs `object` (positions and faces; its own uvs are ignored) carrying `texture` through
  /// `uvs` / `face_uvs` (#F by 3 into uvs) with `camera`, a 3x4 matrix P with q ~ P [p; 1] whose
  /// third row gives w > 0 in front of the camera (any positive scale of P gives the same photo).
  /// Errors: bad sizes or supersample, an invalid mesh, a UV table of another face count or with
  /// indices out of range, an empty texture, non-finite UVs, and a referenced vertex at or behind
  /// the camera plane (w <= 0: there is no clipping), a non-finite light direction or an ambient
  /// outside [0, 1].
  static Expected<SyntheticPhoto> render(const Mesh& object, const TexCoords& uvs, const Triangles& face_uvs,
                                         const MipPyramid& texture, const ProjectionMatrix& camera,
                                         const PhotoRenderOptions& options);

  /// The photo: linear light, premultiplied alpha, options.width x options.height.
  const LinearImage& image() const { return image_; }
  int width() const { return image_.width; }
  int height() const { return image_.height; }
  int supersample() const { return ss_; }
  /// Samples some triangle covers.
  int64_t coveredSamples() const { return covered_samples_; }
  /// Per-pixel coverage: the share (0, 1/s², ..., 1) of each pixel's samples some triangle covers,
  /// width() * height() values, row-major. 1 where the object fills the pixel, 0 on the pure
  /// background, in between on the anti-aliased silhouette (e.g. for a sticker's silhouette mask).
  std::vector<float> coverage() const;

  /// Image position of an object surface point (a vertex, or a face and barycentrics).
  Eigen::Vector2d project(const SurfacePoint& p) const;
  /// Its true camera depth: distance in front of the camera along the optical axis, in object
  /// units (w of the camera normalized so that its third row's first three entries have norm 1;
  /// for P = K [R | t] with K's last row (0, 0, 1) this is w itself).
  double depth(const SurfacePoint& p) const;
  /// Whether the point is truly visible in the photo: it projects inside the image (0 <= x < width,
  /// 0 <= y < height) in front of the camera, and it is not behind the surface the depth buffer
  /// holds at the sample containing its projection. The buffer holds 1 / w at sample centres (1/w
  /// is linear in screen space on a triangle), so the visible surface at the point differs from the
  /// stored value by at most its screen gradient times the distance to the sample centre: the
  /// point passes when 1/w(p) >= B - g * 0.75 - 1e-6 B, with g the larger 1/w gradient (per sample)
  /// of the winning face and of p's own face, 0.75 samples = half a sample diagonal (0.707) plus the
  /// rasterizer's 1/256-sample vertex snapping, and 1e-6 B float rounding of the stored value.
  /// Samples no triangle covers hide nothing. An out-of-range face or vertex gives false.
  bool visible(const SurfacePoint& p) const;

 private:
  SyntheticPhoto() = default;
  bool resolve(const SurfacePoint& p, int32_t& face, Eigen::Vector3d& bary) const;
  Eigen::Vector3d position(int32_t face, const Eigen::Vector3d& bary) const;

  LinearImage image_;
  int ss_ = 1;
  int sw_ = 0, sh_ = 0;      // sample grid size
  ProjectionMatrix camera_;  // normalized: ‖row 2, cols 0..2‖ = 1
  Positions positions_;
  Triangles faces_;
  std::vector<int32_t> vertex_face_;  // a face incident on each vertex, -1 for unreferenced ones
  std::vector<float> face_gradient_;  // per face: |∇(1/w)| in 1/depth units per sample
  std::vector<float> inv_depth_;      // sw_ * sh_: 1/w of the nearest surface, 0 where none
  std::vector<int32_t> sample_face_;  // sw_ * sh_: the face that won, -1 where none
  int64_t covered_samples_ = 0;
};

/// Ground truth helper: the surface point under every atlas texel centre (i + 0.5, j + 0.5), found by
/// rasterizing the atlas triangles (corner k of face f at uvs.row(face_uvs(f, k)) * (width, height))
/// with the painting's rule (core/raster/triangle_raster.h): texels no triangle covers have face -1. Faces with a
/// UV index out of range are skipped; where triangles overlap, the later face wins.
struct TexelSurfacePoints {
  int width = 0, height = 0;
  std::vector<int32_t> face;          // width * height, row-major
  std::vector<Eigen::Vector3f> bary;  // width * height: barycentrics of the centre in that face
  SurfacePoint at(int64_t texel) const { return SurfacePoint::inFace(face[texel], bary[texel].cast<double>()); }
};
TexelSurfacePoints texelSurfacePoints(int width, int height, const TexCoords& uvs, const Triangles& face_uvs);

}  // namespace flexi
