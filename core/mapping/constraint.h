#pragma once
// A user constraint: a point on the mesh and the pixel it must land on in the source image.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/mesh/surface_point.h"

namespace flexi {

/// Image coordinates are pixels of the source image: x right, y down, origin at the top-left
/// corner of the top-left pixel (so the centre of pixel (0,0) is (0.5, 0.5)).
struct Constraint {
  SurfacePoint mesh;
  Eigen::Vector2d image = Eigen::Vector2d::Zero();
};

enum class MappingMode {
  kAffine,             // per-vertex weighted affine camera (paper §4.1)
  kSimilarity,         // per-vertex weighted scaled-orthographic camera M = sKR (paper §4.2)
  kGlobalAffine,       // baseline: one affine camera, uniform weights
  kGlobalPerspective,  // baseline: one 3x4 pinhole camera by normalized DLT
};

/// "affine", "similarity", "global-affine", "global-perspective"
const char* toString(MappingMode mode);
/// Parses the names above; false when `name` is none of them.
bool parseMappingMode(const std::string& name, MappingMode* mode);
/// The fewest constraints a mode accepts: 3 for the affine-family and similarity modes (with
/// fewer than 4 non-coplanar points the out-of-plane part of M is regularized to zero), 6 for
/// global-perspective (a 3x4 camera has 11 degrees of freedom).
int minimumConstraints(MappingMode mode);

}  // namespace flexi
