#include "core/mesh/weld.h"

#include <cstring>
#include <unordered_map>

namespace flexi {

namespace {
struct Key {
  double x, y, z;
  bool operator==(const Key& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct KeyHash {
  size_t operator()(const Key& k) const {
    auto bits = [](double d) {
      if (d == 0.0) d = 0.0;  // fold -0.0 onto +0.0
      uint64_t u;
      std::memcpy(&u, &d, sizeof u);
      return u;
    };
    uint64_t h = bits(k.x) * 0x9E3779B97F4A7C15ull;
    h ^= bits(k.y) + 0x7F4A7C159E3779B9ull + (h << 6) + (h >> 2);
    h ^= bits(k.z) + 0x94D049BB133111EBull + (h << 6) + (h >> 2);
    return static_cast<size_t>(h ^ (h >> 31));
  }
};
}  // namespace

WeldedMesh weldByPosition(const Mesh& mesh) {
  WeldedMesh out;
  const auto nv = mesh.positions.rows();
  out.to_welded.resize(nv);
  std::unordered_map<Key, int32_t, KeyHash> first;
  first.reserve(static_cast<size_t>(nv));
  for (Eigen::Index v = 0; v < nv; ++v) {
    const Key k{mesh.positions(v, 0), mesh.positions(v, 1), mesh.positions(v, 2)};
    auto [it, inserted] = first.try_emplace(k, static_cast<int32_t>(out.from_welded.size()));
    if (inserted) out.from_welded.push_back(InputVertex{static_cast<int32_t>(v)});
    out.to_welded[v] = WeldedVertex{it->second};
  }
  out.positions.resize(static_cast<Eigen::Index>(out.from_welded.size()), 3);
  for (size_t w = 0; w < out.from_welded.size(); ++w) out.positions.row(w) = mesh.positions.row(index(out.from_welded[w]));
  out.faces.resize(mesh.faces.rows(), 3);
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) out.faces(f, k) = index(out.to_welded[mesh.faces(f, k)]);
  return out;
}

}  // namespace flexi
