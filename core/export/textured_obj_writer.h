#pragma once
// Wavefront OBJ export of a textured mesh: the .obj, its .mtl and the texture image beside them.

#include <string>

#include "core/common/status.h"
#include "core/export/encoded_image.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct TexturedObjOptions {
  // Write vn: the mesh's own normals as they are, else area-weighted smooth normals over welded
  // positions (core/mesh/smooth_normals.h), one per vertex. Off: viewers shade as they like.
  bool normals = true;
  // Name of the one material (newmtl / usemtl); must be non-empty, printable, without blanks.
  std::string material_name = "atlas";
};

/// Writes three files: `obj_path` ("dir/name.obj", extension .obj in any case), "dir/name.mtl"
/// and the texture bytes unchanged as "dir/name.png" or "dir/name.jpg" (by its MIME type),
/// overwriting existing ones; the OBJ and MTL refer to the others by bare file name, so the three
/// can be moved together. A failure can leave some of them written.
///
/// The OBJ has `mtllib`, every position of `mesh` as `v` in input order (unreferenced ones too,
/// so vertex i of the file is vertex i of the mesh: OBJ indexes each corner attribute separately
/// and needs no splitting), every atlas UV as `vt` in OBJ's bottom-left convention (u, 1 - v),
/// the normals as `vn` (see the options), one `usemtl` and the faces as `f v/vt[/vn]` in input
/// order and winding. The MTL has one material: Kd 1 1 1, no specular, `map_Kd` the texture.
/// Numbers are printed in the shortest form that reads back as the same double
/// (std::to_chars), so positions round-trip exactly; UVs go through 1 - v twice and come back
/// within 2^-53 (exactly for v >= 0.5 and for dyadic values such as texel corners of
/// power-of-two images).
///
/// Errors: an empty mesh, tables that do not fit (checkTexturedMeshInput), a bad texture
/// (checkEncodedImage), a path not ending in .obj or a bad material name: kInvalidArgument; a file
/// that cannot be written: kIoError naming it. Thread-safe for distinct paths.
Status writeTexturedObj(const std::string& obj_path, const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs,
                        const EncodedImage& texture, const TexturedObjOptions& options = {});

}  // namespace flexi
