#pragma once
// The input checks every textured-mesh exporter shares.

#include "core/common/status.h"
#include "core/mesh/mesh.h"

namespace flexi {

/// OK when `mesh` passes validateMesh() (at least one face, indices in range, finite positions),
/// its normals (when it has them) are finite, and the atlas UV tables fit it: `face_uvs` has one
/// row per face, every index is in [0, #UV), every UV is finite. The mesh's own `uvs` /
/// `face_uvs` are not used by exporters and only have to be consistent. Otherwise
/// kInvalidArgument with a message naming the first offending table and row; more than
/// 2^31 - 1 corners is kResourceExhausted (exporters number split vertices with int32).
Status checkTexturedMeshInput(const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs);

}  // namespace flexi
