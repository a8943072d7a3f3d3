#pragma once
// The per-corner streams a render layer is made of (core/render/renderer.h), built from a mesh, its
// atlas layout and one sticker's mapping: everything per face is computed here once, so neither
// backend does per-texel work beyond the two passes.

#include <span>
#include <vector>

#include "core/atlas/atlas.h"
#include "core/common/status.h"
#include "core/mapping/mapping.h"
#include "core/mesh/mesh.h"
#include "core/render/renderer.h"

namespace flexi {

/// Largest D-Buffer side: the photo's resolution, scaled down (aspect kept) so that its longer
/// side is at most `max_side` (0 = the photo's own resolution).
void dbufferSize(int image_width, int image_height, int max_side, int& width, int& height);

/// Builds the streams of one layer into `geometry` (reusing its storage). Faces with a corner
/// whose T or F is not finite are left out (no constraint reaches them); kept_faces receives the
/// mesh face index of every stream face. image_width/height: the photo; dbuffer_width/height:
/// the D-Buffer (face_slack is computed in its pixels). face_lod = log2 of the larger length of
/// the atlas → image Jacobian's columns (OpenGL's isotropic level of detail), 0 for faces
/// without atlas area. Weights are left empty (all 1).
///
/// `facing`, when given, also fills the normal and toward streams (renderer.h: local culling and
/// view-angle weights) from per-vertex values, 3 floats per mesh vertex each (the vertex normal,
/// and towardLocalCameras of the mapping); otherwise they are left empty.
struct FacingStreams {
  std::span<const float> vertex_normals;  // 3 per vertex
  std::span<const float> vertex_toward;   // 3 per vertex
};
Status buildLayerGeometry(const Triangles& faces, const AtlasLayout& atlas, const Mapping& mapping, int image_width,
                          int image_height, int dbuffer_width, int dbuffer_height, render::LayerGeometry& geometry,
                          std::vector<int32_t>& kept_faces, const FacingStreams* facing = nullptr);

}  // namespace flexi
