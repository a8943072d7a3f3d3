#include "core/export/vertex_split.h"

namespace flexi {

VertexSplit splitVertices(const Triangles& faces, int32_t num_positions, const Triangles& face_uvs,
                          const Triangles* face_normals) {
  FLEXI_ASSERT(face_uvs.rows() == faces.rows(), "splitVertices: face_uvs must have one row per face");
  FLEXI_ASSERT(face_normals == nullptr || face_normals->rows() == faces.rows(),
               "splitVertices: face_normals must have one row per face");
  VertexSplit out;
  const bool by_normal = face_normals != nullptr;
  const Eigen::Index num_faces = faces.rows();
  out.faces.resize(num_faces, 3);
  // The output vertices of one position form a singly linked list (head per position, next per
  // output vertex): the lists are a few entries long, so a linear scan beats hashing triples.
  std::vector<int32_t> head(static_cast<size_t>(num_positions), -1);
  std::vector<int32_t> next;
  const size_t expected = static_cast<size_t>(num_positions) + static_cast<size_t>(num_positions) / 8;
  out.position.reserve(expected);
  out.uv.reserve(expected);
  next.reserve(expected);
  if (by_normal) out.normal.reserve(expected);
  for (Eigen::Index f = 0; f < num_faces; ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t p = faces(f, k), t = face_uvs(f, k), n = by_normal ? (*face_normals)(f, k) : 0;
      FLEXI_ASSERT(p >= 0 && p < num_positions && t >= 0 && n >= 0, "splitVertices: index out of range");
      int32_t s = head[static_cast<size_t>(p)];
      while (s >= 0 && (out.uv[static_cast<size_t>(s)] != t || (by_normal && out.normal[static_cast<size_t>(s)] != n)))
        s = next[static_cast<size_t>(s)];
      if (s < 0) {
        s = static_cast<int32_t>(out.position.size());
        out.position.push_back(p);
        out.uv.push_back(t);
        if (by_normal) out.normal.push_back(n);
        next.push_back(head[static_cast<size_t>(p)]);
        head[static_cast<size_t>(p)] = s;
      }
      out.faces(f, k) = s;
    }
  return out;
}

}  // namespace flexi
