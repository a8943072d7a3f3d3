#pragma once
// Visibility from the local cameras (beyond the paper). The D-Buffer (dbuffer.h) decides which of
// the surfaces that T stacks on one photo pixel the photo shows by closeness to the constraints
// (F), not by occlusion, so near silhouettes it paints texels whose real counterparts face away
// from the camera and picks up the photo's background there. Every vertex has its own
// weak-perspective camera T(p) = M p + c (mapping.h), and with it a viewing direction: a surface
// point is seen only where its normal faces that direction.
//
// Viewing direction. With image x right and y down, the rows m1, m2 of M are the camera's x and
// y axes (scaled) in mesh coordinates, and m1 x m2 points along its optical axis, away from the
// camera (a right-handed x-right, y-down, z-forward camera frame): for the similarity solution
// M = s [r1; r2] it is s² r3, the third row of R. The direction toward the camera is
//     u = -(m1 x m2) / |m1 x m2|.
// For the global modes the per-vertex camera is the Jacobian of the global map at the vertex
// (the local affine approximation of a perspective camera), and u is the same formula.
//
// Facing. At a texel, n and u are the barycentric interpolations of the corners' vertex normal and
// u (not renormalized), and
//     c = n . u / (|n| |u|)   (0 when either is zero),
// the cosine of the angle between the surface normal and the direction to the local camera.
// Culling keeps a texel only where c > min_cos (a grazing threshold; 0.1 is about 84 degrees).
// View-angle blending multiplies a texel's sticker weight by
//     facingWeight(c) = max(1e-3, clamp((c - min_cos) / (1 - min_cos), 0, 1)²),
// so that where stickers overlap, the one that sees the surface head-on dominates one that sees it
// at a grazing angle, and the weight falls continuously to (almost) zero at the culling boundary
// (the floor keeps a painted texel's total weight positive). Both render backends implement these
// two formulas (core/render/renderer.h).

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "core/common/status.h"
#include "core/mapping/mapping.h"

namespace flexi {

struct LocalCullOptions {
  bool enabled = true;      // paint only texels whose surface faces the sticker's local camera
  double min_cos = 0.1;     // grazing threshold on c (above); in [-1, 1)
  bool view_weight = true;  // where stickers overlap, weight each by facingWeight (how head-on it sees the texel)
  bool operator==(const LocalCullOptions&) const = default;
};

/// u = -(m1 x m2) / |m1 x m2| of a local camera, in mesh coordinates; zero when m1 and m2 are
/// parallel or zero (a degenerate camera gives no direction, and c = 0 there).
Eigen::Vector3d towardLocalCamera(const LocalCamera& camera);

/// towardLocalCamera of every vertex of a mapping: 3 floats per vertex (x, y, z), input order.
/// Errors: a mapping whose camera count is not its vertex count.
Expected<std::vector<float>> towardLocalCameras(const Mapping& mapping);

/// c for a normal n and a direction u (any lengths): n . u / (|n| |u|), 0 when either is zero.
inline float facingCos(const float n[3], const float u[3]) {
  const float nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2];
  const float uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
  const float d = n[0] * u[0] + n[1] * u[1] + n[2] * u[2];
  const float len = std::sqrt(nn * uu);
  return len > 0.0f ? d / len : 0.0f;
}

/// The view-angle blend weight above.
inline float facingWeight(float c, float min_cos) {
  float s = (c - min_cos) / (1.0f - min_cos);
  s = s > 0.0f ? (s < 1.0f ? s : 1.0f) : 0.0f;
  const float w = s * s;
  return w > 1e-3f ? w : 1e-3f;
}

/// Checks a LocalCullOptions: min_cos finite and in [-1, 1).
Status validateLocalCull(const LocalCullOptions& options);

}  // namespace flexi
