#pragma once
// The texture atlas the painting stage colours (paper §3, step 1): a piecewise-linear map T_A from
// every mesh face to the atlas image. Either the mesh's own UV layout, or one generated like the
// paper's (Lévy et al. 2002): chart segmentation (core/atlas/chart_segmentation.h), a conformal
// parametrization of every chart (core/atlas/lscm.h) split until it is an embedding, a common
// texel density, and skyline packing (core/atlas/chart_packing.h).
//
// Conventions: UVs are normalized and follow glTF ((0, 0) is the top-left of the image, v grows
// downward); atlas texel (i, j) covers [i, i+1) x [j, j+1) in (u · width, v · height) and belongs
// to a face when the face covers its centre (core/raster/triangle_raster.h). A generated layout is not
// mirrored: a face counter-clockwise seen from outside is counter-clockwise on the image as it is
// displayed, i.e. its signed area (b - a) x (c - a) in (u, v) coordinates is negative.
//
// Guarantees of a generated atlas: every UV lies in [0, 1]; no face is flipped (stats.flipped_faces
// would count faces that the final rounding to atlas coordinates turned over, which only faces
// near the degeneracy threshold could suffer: 0 on every mesh tested); no two faces cover one
// texel centre; two texels covered by different charts are more than `gutter` texels apart in x
// or y (the texels in between are left for gutter dilation); covered texels keep ceil(gutter / 2)
// texels from the border.

#include <Eigen/Core>
#include <cstdint>

#include "core/atlas/progress.h"
#include "core/common/status.h"
#include "core/mesh/mesh.h"
#include "core/mesh/weld.h"

namespace flexi {

inline constexpr int kMinAtlasSize = 256;
inline constexpr int kMaxAtlasSize = 8192;

struct AtlasOptions {
  int size = 1024;           // atlas width = height in texels, kMinAtlasSize … kMaxAtlasSize
  int gutter = 4;            // empty texels kept between charts (bilinear / mip filtering), 0 … 64
  bool use_mesh_uvs = true;  // makeAtlas: reuse the mesh's own UVs when it has them (all in [0, 1])
  // Largest angle in degrees between a face normal and its chart's mean normal, in (0, 90):
  // smaller gives more, flatter charts (less stretch, more gutter); see ChartSegmentationOptions.
  double max_chart_cone_deg = 40.0;
  // Lloyd iterations of the segmentation (recentre the seeds, regrow), >= 0.
  int relaxation_iterations = 3;
  // Preference for round charts in the segmentation, >= 0 (see ChartSegmentationOptions).
  double compactness_weight = 0.1;
  // Rotate charts to their minimum-area bounding rectangle before packing.
  bool rotate_charts = true;
  // Optional: called with the fraction done in [0, 1]; return false to cancel (→ atlasCancelled()).
  AtlasProgress progress;
};

struct AtlasStats {
  int charts = 0;            // charts in the layout (UV islands for a mesh's own layout)
  double utilization = 0.0;  // fraction of atlas texels whose centre some face covers
  // Texture stretch (Sander et al. 2001, core/atlas/stretch.h) in texel space over the faces with
  // surface and texture area: L2 area-weighted over faces, L∞ the worst face; 1 = isometric up
  // to one global scale.
  double stretch_l2 = 1.0;
  double stretch_linf = 1.0;
  // Faces without surface area (chart -1); for a mesh's own layout also faces whose UV triangle
  // has no area (they are not part of the stretch).
  int degenerate_faces = 0;
  // Faces mirrored relative to their chart: for a generated atlas, charted faces whose signed
  // area in (u, v) is not negative (see the conventions above); for a mesh's own layout, faces
  // whose UV orientation is opposite to the area-weighted majority of their island (folds;
  // mirrored islands as a whole are not counted).
  int flipped_faces = 0;
  double seconds = 0.0;    // wall-clock time of the call
  bool generated = false;  // true when the layout was generated, false when it is the mesh's own
};

/// The atlas a mesh is painted into: per-corner UVs (glTF convention, (0,0) top-left) at a size.
struct AtlasLayout {
  int width = 0, height = 0;        // texels
  const TexCoords* uvs = nullptr;   // #UV by 2
  const Triangles* face_uvs = nullptr;  // #F by 3 into uvs, mesh face order
};

struct Atlas {
  int width = 0, height = 0;  // texels
  TexCoords uvs;              // #UV by 2, normalized, glTF convention (top-left origin, v down)
  Triangles face_uvs;         // #F by 3 into uvs, one row per mesh face in mesh order
  Eigen::VectorXi chart;      // #F chart id in [0, stats.charts), -1 for faces without area
  AtlasStats stats;

  /// The layout to paint into: these UVs at the atlas's size, or at another (a preview's half size).
  AtlasLayout layout() const { return {width, height, &uvs, &face_uvs}; }
  AtlasLayout layout(int w, int h) const { return {w, h, &uvs, &face_uvs}; }
};

/// The mesh's own layout as an atlas of width x height texels (each in [kMinAtlasSize,
/// kMaxAtlasSize]): uvs and face_uvs are copied exactly, charts are its UV islands (faces joined
/// through edges whose two endpoints have the same position and the same UV values), and the
/// stats describe it. Errors: a mesh that fails validateMesh or has no UVs, bad sizes
/// (kInvalidArgument).
Expected<Atlas> atlasFromMeshUVs(const Mesh& mesh, int width, int height);

/// Generates a layout for `mesh` (which must pass validateMesh; its UVs are ignored) with the
/// guarantees above. Thread-safe (no shared state); charts are parametrized in parallel on the
/// TBB pool (the layout is the same whichever thread takes which chart). Unreferenced vertices are ignored; degenerate
/// faces (no area) get chart -1 and UVs collapsed to one point, a vertex of a chart they touch when there is one.
/// Errors: bad mesh or options (kInvalidArgument), more charts than fit at any scale with this gutter
/// (kResourceExhausted), cancellation (atlasCancelled()).
Expected<Atlas> generateAtlas(const Mesh& mesh, const AtlasOptions& options = {});

/// atlasFromMeshUVs(mesh, size, size) when `options.use_mesh_uvs` and the mesh has UVs, all of
/// them used by its faces in [0, 1]; generateAtlas otherwise. Errors as those.
Expected<Atlas> makeAtlas(const Mesh& mesh, const AtlasOptions& options = {});

/// The three above with the mesh's welded view already computed (core/mesh/topology.h); `welded`
/// must be weldByPosition(mesh).
Expected<Atlas> atlasFromMeshUVs(const Mesh& mesh, int width, int height, const WeldedMesh& welded);
Expected<Atlas> generateAtlas(const Mesh& mesh, const AtlasOptions& options, const WeldedMesh& welded);
Expected<Atlas> makeAtlas(const Mesh& mesh, const AtlasOptions& options, const WeldedMesh& welded);

}  // namespace flexi
