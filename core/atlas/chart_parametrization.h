#pragma once
// The flattening of one chart into the plane, by the cheapest method that gives an embedding
// (no folded face, no self-overlap; core/atlas/chart_embedding.h):
//   - one face: its own plane (exact);
//   - a planar chart (all normals within ~1.4e-6 rad of their mean): orthogonal projection onto
//     that plane (exact);
//   - otherwise LSCM (core/atlas/lscm.h);
//   - when LSCM folds or overlaps: orthogonal projection onto the plane of the mean normal, if no
//     normal is tilted more than 60° from it (the projection shrinks a face by the cosine of its
//     tilt: beyond that, splitting the chart serves better). A conformal map keeps angles, so a
//     boundary vertex whose faces add up to more than 2π (a saddle on a noisy surface) must
//     overlap under LSCM, while a projection within such a cone cannot fold and overlaps only if
//     the chart spirals over itself.
// The caller splits charts for which no method succeeds (core/atlas/chart_mesh.h, bisect).

#include <cstdint>

#include "core/atlas/chart_mesh.h"
#include "core/mesh/mesh.h"

namespace flexi {

enum class ChartFlattening : uint8_t { kFailed, kSingleFace, kPlanar, kLscm, kProjection };

/// "failed", "single face", "planar", "LSCM", "projection".
const char* toString(ChartFlattening method);

struct ChartParametrization {
  TexCoords uv;  // #chart vertices by 2, v up: faces counter-clockwise; empty when kFailed
  ChartFlattening method = ChartFlattening::kFailed;
};

/// Flattens `chart` (non-degenerate faces connected through shared chart vertices). Thread-safe.
ChartParametrization parametrizeChart(const ChartMesh& chart);

}  // namespace flexi
