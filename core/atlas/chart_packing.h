#pragma once
// Packing of parametrized charts into a square or rectangular texture atlas. Each chart is
// rotated to its minimum-area bounding rectangle (long side horizontal), rasterized at the
// candidate scale by the renderer's own rule (core/raster/triangle_raster.h: texels whose centre a
// triangle covers; per column, the rows between the first and the last covered one) and placed
// by a skyline ("Tetris", as in Lévy et al. 2002) packer: charts in order of decreasing height
// drop from the top onto the lower envelope of the charts already placed, in the quarter turn and
// at the column where their bottom comes to rest highest. One global scale (texels per chart
// unit), so every chart gets the same texel density, is searched by bisection for the largest
// that fits.
//
// Guarantees of the result, checked texel by texel on the returned coordinates scaled back to
// texels (u · width, v · height), exactly as a consumer rasterizes them:
//   - two texels covered by different charts are more than `gutter` texels apart in x or in y
//     (at least `gutter` empty texels between charts, in every direction, diagonals included);
//   - every coordinate lies in [0, 1], and covered texels keep ceil(gutter / 2) texels from the
//     atlas border (so a repeat-wrapped sampler also sees `gutter` texels between charts);
//   - a chart too small to cover any texel centre reserves the texel containing its first vertex
//     like a covered one, so every chart owns at least one texel.

#include <cstdint>
#include <span>
#include <vector>

#include "core/atlas/progress.h"
#include "core/common/status.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct PackingChart {
  TexCoords uv;     // #V by 2 chart coordinates (x right, y down), one unit for all charts, any placement
  Triangles faces;  // #F by 3 into uv; rotations keep the faces' orientation (no mirroring)
};

struct ChartPackingOptions {
  int width = 1024;   // atlas width in texels, 1 … 16384
  int height = 1024;  // atlas height in texels, 1 … 16384
  int gutter = 4;     // empty texels between any two charts, >= 0
  // Rotate charts to their minimum-area bounding rectangle and try its four quarter turns (else
  // they keep their orientation).
  bool rotate = true;
  // Bisection stops when the scale is known within this relative tolerance, in (0, 1).
  double scale_tolerance = 0.005;
  // Progress of this stage, [0, 1]; return false to cancel.
  AtlasProgress progress;
};

struct ChartPacking {
  // Per chart: #V by 2 normalized atlas coordinates in [0, 1] (x / width right, y / height down;
  // with a y-down chart input this is the glTF convention).
  std::vector<TexCoords> uv;
  double scale = 0.0;          // texels per chart unit
  int64_t covered_texels = 0;  // texels whose centre a chart face covers (each counted once)
  // Charts in which two of the chart's own faces cover one texel centre (a self-overlap at this
  // scale): the caller should split them and pack again. Empty for embedded charts.
  std::vector<int32_t> self_overlapping;
};

/// Packs `charts` (each with at least one face; coordinates finite). Errors: bad options or charts
/// (kInvalidArgument); the charts do not fit at any scale, i.e. the atlas is too small for the
/// number of charts and the gutter (kResourceExhausted); cancellation (atlasCancelled()).
/// Time: one rasterization of every chart per bisection step (about log2(1 / scale_tolerance)).
Expected<ChartPacking> packCharts(std::span<const PackingChart> charts, const ChartPackingOptions& options = {});

}  // namespace flexi
