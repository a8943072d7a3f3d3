#pragma once
// Smooth vertex normals for meshes that come without any, as exporters write them.

#include "core/mesh/mesh.h"
#include "core/mesh/weld.h"

namespace flexi {

/// Area-weighted vertex normals over the position-welded mesh (core/mesh/weld.h): every input
/// vertex gets the normalised sum of the cross products (b - a) x (c - a) (twice the area times
/// the unit normal) of the faces around its welded node, so vertices duplicated at UV seams get
/// one normal and the seam does not show in the shading. Counter-clockwise faces give outward
/// normals.
///
/// Returns #V by 3 unit vectors indexed like `mesh.positions`. A vertex used by no face, or whose
/// faces' cross products sum to zero (degenerate or cancelling faces), gets (0, 0, 1) so every
/// row is a valid unit normal. Precondition: validateMesh(mesh) is OK. O(V + F).
Normals smoothVertexNormals(const Mesh& mesh);
/// The same over the mesh's welded view, already computed (core/mesh/topology.h).
Normals smoothVertexNormals(const Mesh& mesh, const WeldedMesh& welded);

}  // namespace flexi
