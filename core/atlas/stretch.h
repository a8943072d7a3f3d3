#pragma once
// Texture stretch of a parametrization (Sander, Snyder, Gortler, Hoppe, "Texture Mapping
// Progressive Meshes", 2001): per face, the singular values Γ ≥ γ of the Jacobian of the affine
// map from texture space to the surface; L2 = sqrt((Γ² + γ²) / 2) is the root-mean-square stretch
// over all directions, L∞ = Γ the worst direction.

#include <cstdint>
#include <vector>

#include "core/mesh/mesh.h"

namespace flexi {

struct StretchMetrics {
  // sqrt(Σ A_T L2(T)² / Σ A_T) over the counted faces (A_T the surface area), times
  // sqrt(Σ texture area / Σ surface area): 1 for an isometry up to one global scale, larger
  // otherwise. 1 when no face is counted.
  double l2 = 1.0;
  // max over counted faces of Γ(T) with the same normalization; >= l2.
  double linf = 1.0;
  // Faces counted: positive surface area and positive texture area (of either orientation).
  int64_t faces = 0;
};

/// Stretch of the per-corner texture coordinates `uvs` (#UV by 2, indexed by `face_uvs` #F by 3)
/// over the surface `positions` (#V by 3) / `faces` (#F by 3). Texture coordinates are multiplied
/// by (u_scale, v_scale) first, e.g. by an atlas's width and height so that stretch is measured in
/// texels (a non-square atlas stretches normalized coordinates). Faces with `exclude[f]` set (when
/// `exclude` is not null, #F entries), without surface area or without texture area are skipped.
/// Indices must be valid (callers validate).
StretchMetrics textureStretch(const Positions& positions, const Triangles& faces, const TexCoords& uvs,
                              const Triangles& face_uvs, double u_scale = 1.0, double v_scale = 1.0,
                              const std::vector<uint8_t>* exclude = nullptr);

}  // namespace flexi
