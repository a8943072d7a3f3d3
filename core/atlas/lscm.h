#pragma once
// Least Squares Conformal Maps (Lévy, Petitjean, Ray, Maillot 2002): the parametrization of one
// texture chart. Each triangle contributes |∂U/∂z̄|² · area, the squared violation of the
// Cauchy–Riemann equations of the piecewise-linear map U = u + iv in the triangle's own
// orthonormal frame; two pinned vertices remove the similarity the energy does not see, and the
// remaining least-squares problem is solved through its normal equations by a sparse Cholesky
// factorization (CHOLMOD with an AMD ordering: simplicial for small charts, supernodal for large ones).
// Thread-safe: no shared state.

#include <cstdint>

#include "core/common/status.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct LscmOptions {
  // The two pinned vertices (distinct, referenced by a face), or -1 for both to choose two
  // boundary vertices far apart (the farthest from the farthest from a first boundary vertex).
  int32_t pin0 = -1;
  int32_t pin1 = -1;
};

/// The LSCM of a chart: `positions` #V by 3, `faces` #F by 3 into them, every face with an area of
/// its own (not degenerate), all faces connected through shared edges (two faces sharing an edge
/// use the same two vertex indices). Returns #V by 2 (u, v) in the mathematical convention (v up):
/// pin0 at (0, 0), pin1 at (|pin1 - pin0|, 0); a face keeps its orientation (counter-clockwise
/// around its normal becomes counter-clockwise in (u, v)) unless the map folds it. A developable
/// chart comes out isometric up to that similarity. Vertices no face uses get (0, 0).
/// Errors: bad indices or pins, no faces (kInvalidArgument); disconnected charts, degenerate faces,
/// coincident pins, a singular system (kFailedPrecondition).
/// O(F) assembly plus the factorization (about O(V^1.5) for a disc-like chart).
Expected<TexCoords> lscm(const Positions& positions, const Triangles& faces, const LscmOptions& options = {});

}  // namespace flexi
