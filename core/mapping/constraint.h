#pragma once
// A user constraint: a point on the mesh and the pixel it must land on in the source image.

#include <Eigen/Core>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/mesh/surface_point.h"

namespace flexi {

/// Image coordinates are pixels of the source image: x right, y down, origin at the top-left
/// corner of the top-left pixel (so the centre of pixel (0,0) is (0.5, 0.5)).
struct Constraint {
  SurfacePoint mesh;
  Eigen::Vector2d image = Eigen::Vector2d::Zero();
  bool operator==(const Constraint&) const = default;
};

enum class MappingMode {
  kAffine,             // per-vertex weighted affine camera (paper §4.1)
  kSimilarity,         // per-vertex weighted scaled-orthographic camera M = sKR (paper §4.2)
  kGlobalAffine,       // baseline: one affine camera, uniform weights
  kGlobalPerspective,  // baseline: one 3x4 pinhole camera by normalized DLT
  kPerspective,        // a global pinhole camera plus the local affine MLS of its residuals (beyond the paper)
  kAuto,               // per sticker, the one of affine, similarity, perspective that predicts left-out constraints best
};

/// The mode of a sticker or constraint set that names none (CLI, REST, WebSocket alike): auto, which
/// meets its targets on the ground-truth scenes (README "The mapping").
inline constexpr MappingMode kDefaultMappingMode = MappingMode::kAuto;

/// Every mode, in the order the names are listed to users.
inline constexpr MappingMode kAllMappingModes[] = {MappingMode::kAffine,       MappingMode::kSimilarity,
                                                   MappingMode::kPerspective,  MappingMode::kAuto,
                                                   MappingMode::kGlobalAffine, MappingMode::kGlobalPerspective};

/// "affine", "similarity", "perspective", "auto", "global-affine", "global-perspective"
const char* toString(MappingMode mode);
/// Parses the names above. kInvalidArgument "expected one of affine, similarity, perspective,
/// auto, global-affine, global-perspective, got \"x\"" otherwise (callers prefix the field).
Expected<MappingMode> parseMappingMode(std::string_view name);
/// The fewest constraints a mode accepts: 3 for the affine-family, similarity, perspective and
/// auto modes (with fewer than 4 non-coplanar points the out-of-plane part of M is regularized to
/// zero; perspective uses its camera only from 6 non-coplanar points and is the affine mapping
/// below), 6 for global-perspective (a 3x4 camera has 11 degrees of freedom).
int minimumConstraints(MappingMode mode);

}  // namespace flexi
