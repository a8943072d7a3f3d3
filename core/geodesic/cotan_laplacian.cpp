#include "core/geodesic/cotan_laplacian.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/mesh/topology.h"

namespace flexi {

namespace {

Status validateInput(const Positions& V, const Triangles& F) {
  if (V.rows() == 0) return invalidArgument("mesh has no vertices");
  if (F.rows() == 0) return invalidArgument("mesh has no faces");
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (!V.row(v).allFinite()) return invalidArgument("vertex " + std::to_string(v) + " has a non-finite coordinate");
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (F(f, k) < 0 || F(f, k) >= V.rows())
        return invalidArgument("vertex index of face " + std::to_string(f) + " corner " + std::to_string(k) + " is " +
                               std::to_string(F(f, k)) + ", outside [0, " + std::to_string(V.rows()) + ")");
  return Status::ok();
}

}  // namespace

Expected<CotanOperators> CotanOperators::create(const Positions& V, const Triangles& F, const CotanOptions& options) {
  FLEXI_RETURN_IF_ERROR(validateInput(V, F));
  if (!(options.degenerate_area_ratio >= 0.0) || !std::isfinite(options.degenerate_area_ratio))
    return invalidArgument("degenerate_area_ratio must be finite and >= 0");
  if (!(options.max_cotangent > 0.0)) return invalidArgument("max_cotangent must be > 0");

  CotanOperators op;
  const int32_t nv = static_cast<int32_t>(V.rows());
  const int32_t nf = static_cast<int32_t>(F.rows());
  op.num_vertices_ = nv;
  op.num_faces_ = nf;
  op.degenerate_.assign(static_cast<size_t>(nf), 0);
  op.live_.assign(static_cast<size_t>(nv), 0);
  op.mass_ = Eigen::VectorXd::Zero(nv);

  // Scale for the degeneracy test: mean edge length over all faces.
  double edge_sum = 0.0;
  for (int32_t f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) edge_sum += (V.row(F(f, (k + 1) % 3)) - V.row(F(f, k))).norm();
  const double mean_all = edge_sum / (3.0 * nf);
  const double area_threshold = options.degenerate_area_ratio * mean_all * mean_all;

  // Per-face geometry. Corner cotangents are kept for the Laplacian assembly below.
  struct Cot {
    double c[3];
  };
  std::vector<Cot> cots;
  cots.reserve(static_cast<size_t>(nf));
  op.face_data_.reserve(static_cast<size_t>(nf));
  double live_edge_sum = 0.0;
  for (int32_t f = 0; f < nf; ++f) {
    const int32_t i0 = F(f, 0), i1 = F(f, 1), i2 = F(f, 2);
    if (i0 == i1 || i1 == i2 || i2 == i0) {
      op.degenerate_[f] = 1;
      continue;
    }
    const Eigen::Vector3d p[3] = {V.row(i0).transpose(), V.row(i1).transpose(), V.row(i2).transpose()};
    // e[k] is the edge opposite corner k, counter-clockwise.
    const Eigen::Vector3d e[3] = {p[2] - p[1], p[0] - p[2], p[1] - p[0]};
    const double len2[3] = {e[0].squaredNorm(), e[1].squaredNorm(), e[2].squaredNorm()};
    // Cross product of the two shorter edges (the apex is the corner opposite the longest edge):
    // the most accurate of the three equivalent expressions for needles.
    const int longest = (len2[0] >= len2[1] && len2[0] >= len2[2]) ? 0 : (len2[1] >= len2[2] ? 1 : 2);
    const int a = (longest + 1) % 3, b = (longest + 2) % 3;  // edges e[a], e[b] meet at corner `longest`
    // (p_a' - p_apex) x (p_b' - p_apex) with counter-clockwise order: -e[b] x e[a] = e[a] x e[b].
    const Eigen::Vector3d n = e[a].cross(e[b]);
    const double twice_area = n.norm();
    const double area = 0.5 * twice_area;
    if (!(area > area_threshold) || !(twice_area > 0.0)) {
      op.degenerate_[f] = 1;
      continue;
    }
    const Eigen::Vector3d unit_n = n / twice_area;
    FaceData fd;
    fd.v[0] = i0;
    fd.v[1] = i1;
    fd.v[2] = i2;
    fd.face = f;
    fd.area = area;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d g = unit_n.cross(e[k]) / twice_area;
      for (int d = 0; d < 3; ++d) fd.grad_basis[k][d] = g[d];
    }
    op.face_data_.push_back(fd);
    Cot c;
    double max_abs = 0.0;
    for (int k = 0; k < 3; ++k) {
      // cot at corner k = (edge to next)·(edge to previous) / 2A = −e[k+1]·e[k+2] / 2A.
      c.c[k] = -e[(k + 1) % 3].dot(e[(k + 2) % 3]) / twice_area;
      max_abs = std::max(max_abs, std::abs(c.c[k]));
    }
    if (max_abs > options.max_cotangent) {
      const double s = options.max_cotangent / max_abs;
      for (double& x : c.c) x *= s;
      ++op.num_clamped_;
    }
    cots.push_back(c);
    for (int k = 0; k < 3; ++k) {
      op.mass_[fd.v[k]] += area / 3.0;
      op.live_[static_cast<size_t>(fd.v[k])] = 1;
    }
    op.total_area_ += area;
    live_edge_sum += std::sqrt(len2[0]) + std::sqrt(len2[1]) + std::sqrt(len2[2]);
  }
  if (op.face_data_.empty())
    return failedPrecondition("all " + std::to_string(nf) + " faces are degenerate (zero area or repeated indices)");
  op.mean_edge_ = live_edge_sum / (3.0 * static_cast<double>(op.face_data_.size()));

  // Compressed-column assembly on the pattern {diagonal} ∪ {edges of non-degenerate faces}.
  // Building the pattern from the adjacency and then scattering into it avoids a triplet list of
  // 12 entries per face (a quarter of a gigabyte at a million faces).
  Triangles live_faces(static_cast<Eigen::Index>(op.face_data_.size()), 3);
  for (size_t i = 0; i < op.face_data_.size(); ++i)
    for (int k = 0; k < 3; ++k) live_faces(static_cast<Eigen::Index>(i), k) = op.face_data_[i].v[k];
  const VertexAdjacency adj = vertexAdjacency(nv, live_faces);
  std::vector<int32_t> outer(static_cast<size_t>(nv) + 1, 0);
  for (int32_t v = 0; v < nv; ++v) outer[v + 1] = outer[v] + adj.degree(v) + 1;
  const size_t nnz = static_cast<size_t>(outer[nv]);
  std::vector<int32_t> inner(nnz);
  std::vector<double> values(nnz, 0.0);
  std::vector<int32_t> diag(static_cast<size_t>(nv));
  for (int32_t v = 0; v < nv; ++v) {
    int32_t out = outer[v];
    bool placed = false;
    for (int32_t i = adj.offsets[v]; i < adj.offsets[v + 1]; ++i) {
      const int32_t u = adj.neighbors[i];
      if (!placed && u > v) {
        diag[v] = out;
        inner[out++] = v;
        placed = true;
      }
      inner[out++] = u;
    }
    if (!placed) {
      diag[v] = out;
      inner[out++] = v;
    }
  }
  auto at = [&](int32_t row, int32_t col) -> double& {
    const auto b = inner.begin() + outer[col], e = inner.begin() + outer[col + 1];
    const auto it = std::lower_bound(b, e, row);
    FLEXI_ASSERT(it != e && *it == row, "Laplacian pattern misses an edge of a live face");
    return values[static_cast<size_t>(it - inner.begin())];
  };
  for (size_t i = 0; i < op.face_data_.size(); ++i) {
    const FaceData& fd = op.face_data_[i];
    for (int k = 0; k < 3; ++k) {
      const int32_t j = fd.v[(k + 1) % 3], l = fd.v[(k + 2) % 3];
      const double w = 0.5 * cots[i].c[k];
      at(j, l) -= w;
      at(l, j) -= w;
      values[static_cast<size_t>(diag[j])] += w;
      values[static_cast<size_t>(diag[l])] += w;
    }
  }
  op.laplacian_ = Eigen::Map<const Eigen::SparseMatrix<double>>(nv, nv, static_cast<Eigen::Index>(nnz), outer.data(),
                                                                inner.data(), values.data());
  return op;
}

FaceVectors CotanOperators::gradient(const Eigen::Ref<const Eigen::VectorXd>& u) const {
  FLEXI_ASSERT(u.size() == num_vertices_, "gradient: u must have one value per vertex");
  FaceVectors g = FaceVectors::Zero(num_faces_, 3);
  for (const FaceData& fd : face_data_) {
    const double u0 = u[fd.v[0]], u1 = u[fd.v[1]], u2 = u[fd.v[2]];
    for (int d = 0; d < 3; ++d)
      g(fd.face, d) = u0 * fd.grad_basis[0][d] + u1 * fd.grad_basis[1][d] + u2 * fd.grad_basis[2][d];
  }
  return g;
}

Eigen::VectorXd CotanOperators::divergence(const FaceVectors& X) const {
  FLEXI_ASSERT(X.rows() == num_faces_, "divergence: X must have one row per face");
  Eigen::VectorXd div = Eigen::VectorXd::Zero(num_vertices_);
  for (const FaceData& fd : face_data_) {
    const double x0 = X(fd.face, 0), x1 = X(fd.face, 1), x2 = X(fd.face, 2);
    for (int k = 0; k < 3; ++k)
      div[fd.v[k]] -= fd.area * (fd.grad_basis[k][0] * x0 + fd.grad_basis[k][1] * x1 + fd.grad_basis[k][2] * x2);
  }
  return div;
}

Expected<Eigen::SparseMatrix<double>> cotanLaplacian(const Positions& V, const Triangles& F,
                                                     const CotanOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(CotanOperators op, CotanOperators::create(V, F, options));
  return op.laplacian();
}

Expected<Eigen::VectorXd> lumpedMass(const Positions& V, const Triangles& F, const CotanOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(CotanOperators op, CotanOperators::create(V, F, options));
  return op.mass();
}

}  // namespace flexi
