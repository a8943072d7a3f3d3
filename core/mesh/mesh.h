#pragma once
// The triangle mesh every engine stage works on.

#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "core/common/status.h"

namespace flexi {

using Positions = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;   // #V by 3
using Triangles = Eigen::Matrix<int32_t, Eigen::Dynamic, 3, Eigen::RowMajor>;  // #F by 3
using TexCoords = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;   // #UV by 2
using Normals = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;     // #N by 3

/// A triangle mesh as read from a file.
///
/// Vertices are kept exactly as the file lists them, in file order, including duplicates and
/// unreferenced ones: every per-vertex output of the engine is indexed like `positions`.
/// Geometry processing works on the position-welded view (see core/mesh/weld.h), so
/// connectivity is over positions while seams in the UV layout survive.
///
/// UVs and normals are per corner: corner k of face f uses `uvs.row(face_uvs(f, k))`. Either
/// table is empty when the file has no such attribute; when present it has one row per face.
/// UVs follow the glTF convention: (0,0) is the top-left of the texture image, v grows downward.
/// Readers convert OBJ's bottom-left convention.
struct Mesh {
  Positions positions;  // #V by 3, in the file's own units and coordinates
  Triangles faces;      // #F by 3, indices into positions, counter-clockwise when seen from outside

  TexCoords uvs;           // #UV by 2, may be empty
  Triangles face_uvs;      // #F by 3 into uvs, or 0 rows when the mesh has no UVs
  Normals normals;         // #N by 3, may be empty
  Triangles face_normals;  // #F by 3 into normals, or 0 rows

  /// Triangle index -> index of the polygon it came from in the file (after triangulation of
  /// polygons). Empty when every input face was a triangle (then the map is the identity).
  Eigen::VectorXi source_face;

  std::string texture_path;  // a texture the file refers to (OBJ map_Kd, glTF image uri), may be empty

  int32_t numVertices() const { return static_cast<int32_t>(positions.rows()); }
  int32_t numFaces() const { return static_cast<int32_t>(faces.rows()); }
  bool hasUVs() const { return face_uvs.rows() == faces.rows() && faces.rows() > 0 && uvs.rows() > 0; }
  bool hasNormals() const { return face_normals.rows() == faces.rows() && faces.rows() > 0 && normals.rows() > 0; }
};

/// Checks the structural invariants a reader must guarantee: at least one face, all indices in
/// range, finite coordinates, attribute tables sized consistently. Returns a message naming the
/// first offending element.
Status validateMesh(const Mesh& mesh);

/// Length of the diagonal of the axis-aligned bounding box of the referenced vertices.
double boundingBoxDiagonal(const Positions& positions, const Triangles& faces);

}  // namespace flexi
