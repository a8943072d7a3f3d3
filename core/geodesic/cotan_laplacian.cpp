#include "core/geodesic/cotan_laplacian.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>

#include "core/mesh/topology.h"

namespace flexi {

namespace {

static_assert(sizeof(CotanOperators::FaceData) == 72, "FaceData layout is documented as 72 bytes");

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

const char* toString(CotanTriangulation triangulation) {
  switch (triangulation) {
    case CotanTriangulation::kInput:
      return "input";
    case CotanTriangulation::kIntrinsicDelaunay:
      return "intrinsic-delaunay";
  }
  return "unknown";
}

Expected<CotanOperators> CotanOperators::create(const Positions& V, const Triangles& F, const CotanOptions& options) {
  if (options.triangulation == CotanTriangulation::kIntrinsicDelaunay) {
    FLEXI_ASSIGN_OR_RETURN(IntrinsicTriangulation T, IntrinsicTriangulation::create(V, F, options.intrinsic));
    return create(T);
  }
  if (options.triangulation != CotanTriangulation::kInput) return invalidArgument("unknown triangulation");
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

  // Per-face geometry.
  op.face_data_.reserve(static_cast<size_t>(nf));
  double live_edge_sum = 0.0;
  for (int32_t f = 0; f < nf; ++f) {
    const int32_t i0 = F(f, 0), i1 = F(f, 1), i2 = F(f, 2);
    if (i0 == i1 || i1 == i2 || i2 == i0) {
      op.degenerate_[f] = 1;
      continue;
    }
    const Eigen::Vector3d p0 = V.row(i0).transpose(), p1 = V.row(i1).transpose(), p2 = V.row(i2).transpose();
    // e[k] is the edge opposite corner k, counter-clockwise.
    const Eigen::Vector3d e[3] = {p2 - p1, p0 - p2, p1 - p0};
    const double len2[3] = {e[0].squaredNorm(), e[1].squaredNorm(), e[2].squaredNorm()};
    // Cross product of the two shorter edges (the apex is the corner opposite the longest edge):
    // the most accurate of the three equivalent expressions for needles. e[a] and e[b] meet at
    // the apex, and e[a] × e[b] is the counter-clockwise normal for any cyclic (a, b).
    const int longest = (len2[0] >= len2[1] && len2[0] >= len2[2]) ? 0 : (len2[1] >= len2[2] ? 1 : 2);
    const Eigen::Vector3d n = e[(longest + 1) % 3].cross(e[(longest + 2) % 3]);
    const double twice_area = n.norm();
    const double area = 0.5 * twice_area;
    if (!(area > area_threshold) || !(twice_area > 0.0)) {
      op.degenerate_[f] = 1;
      continue;
    }
    const Eigen::Vector3d unit_n = n / twice_area;
    const Eigen::Vector3d g0 = unit_n.cross(e[0]) / twice_area, g1 = unit_n.cross(e[1]) / twice_area;
    FaceData fd;
    fd.v[0] = i0;
    fd.v[1] = i1;
    fd.v[2] = i2;
    fd.face = f;
    fd.area = area;
    for (int d = 0; d < 3; ++d) {
      fd.grad0[d] = g0[d];
      fd.grad1[d] = g1[d];
    }
    op.face_data_.push_back(fd);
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

  // Cotangents per corner, from the stiffness K_ij = A ∇φ_i·∇φ_j = −½ cot of the corner
  // opposite edge ij (i ≠ j), scaled per face when a needle exceeds max_cotangent.
  std::vector<double> cot(3 * op.face_data_.size());
  for (size_t i = 0; i < op.face_data_.size(); ++i) {
    const FaceData& fd = op.face_data_[i];
    const Eigen::Vector3d g0(fd.grad0[0], fd.grad0[1], fd.grad0[2]), g1(fd.grad1[0], fd.grad1[1], fd.grad1[2]);
    const Eigen::Vector3d g2 = -(g0 + g1);
    double* c = &cot[3 * i];
    c[0] = -2.0 * fd.area * g1.dot(g2);
    c[1] = -2.0 * fd.area * g2.dot(g0);
    c[2] = -2.0 * fd.area * g0.dot(g1);
    const double max_abs = std::max({std::abs(c[0]), std::abs(c[1]), std::abs(c[2])});
    if (max_abs > options.max_cotangent) {
      const double s = options.max_cotangent / max_abs;
      for (int k = 0; k < 3; ++k) c[k] *= s;
      ++op.num_clamped_;
    }
  }
  op.assemble(cot);
  return op;
}

CotanOperators CotanOperators::create(const IntrinsicTriangulation& T) {
  CotanOperators op;
  const int32_t nv = T.numVertices(), nf = T.numFaces();
  op.num_vertices_ = nv;
  op.num_faces_ = nf;
  op.triangulation_ = CotanTriangulation::kIntrinsicDelaunay;
  op.intrinsic_stats_ = T.stats();
  op.degenerate_.assign(static_cast<size_t>(nf), 0);
  op.live_.assign(static_cast<size_t>(nv), 0);
  op.mass_ = Eigen::VectorXd::Zero(nv);
  op.mean_edge_ = T.meanInputEdgeLength();
  op.face_data_.resize(static_cast<size_t>(nf));
  std::vector<double> cot(3 * static_cast<size_t>(nf));
  for (int32_t f = 0; f < nf; ++f) {
    const int32_t h = 3 * f;
    // l[k]: length of the edge opposite corner k (halfedge h + k runs from corner k to k + 1).
    const double l[3] = {T.length(h + 1), T.length(h + 2), T.length(h)};
    const double area = T.area(f);
    FLEXI_ASSERT(area > 0.0, "intrinsic triangulation: face " + std::to_string(f) + " has no area");
    const double share = T.isTufted(f) ? 0.5 : 1.0;
    // Layout: corner 0 at the origin, corner 1 at (l2, 0), corner 2 above the x axis.
    const double x2 = (l[2] * l[2] + l[1] * l[1] - l[0] * l[0]) / (2.0 * l[2]), y2 = 2.0 * area / l[2];
    const Eigen::Vector2d p0(0.0, 0.0), p1(l[2], 0.0), p2(x2, y2);
    // ∇φ_k = rot90(e_k) / (2A), e_k the edge opposite corner k, counter-clockwise.
    const Eigen::Vector2d e0 = p2 - p1, e1 = p0 - p2;
    FaceData& fd = op.face_data_[static_cast<size_t>(f)];
    for (int k = 0; k < 3; ++k) fd.v[k] = T.vertex(h + k);
    fd.face = f;
    fd.area = share * area;
    fd.grad0[0] = -e0.y() / (2.0 * area);
    fd.grad0[1] = e0.x() / (2.0 * area);
    fd.grad1[0] = -e1.y() / (2.0 * area);
    fd.grad1[1] = e1.x() / (2.0 * area);
    fd.grad0[2] = fd.grad1[2] = 0.0;
    // The cotangents straight from the lengths — the very numbers the Delaunay test used, so the
    // edge weights keep the sign the flips gave them.
    for (int k = 0; k < 3; ++k) {
      const double a = l[(k + 1) % 3], b = l[(k + 2) % 3];
      cot[3 * static_cast<size_t>(f) + k] = share * (a * a + b * b - l[k] * l[k]) / (4.0 * area);
    }
    for (int k = 0; k < 3; ++k) {
      op.mass_[fd.v[k]] += fd.area / 3.0;
      op.live_[static_cast<size_t>(fd.v[k])] = 1;
    }
    op.total_area_ += fd.area;
  }
  op.assemble(cot);
  return op;
}

void CotanOperators::assemble(const std::vector<double>& cot) {
  // Compressed-column assembly, straight into the matrix's arrays, on the pattern
  // {diagonal} ∪ {edges of the live faces}. Building the pattern from the adjacency and
  // scattering into it avoids a triplet list of 12 entries per face (a quarter of a gigabyte at a
  // million faces).
  const int32_t nv = num_vertices_;
  VertexAdjacency adj;
  {
    Triangles live_faces(static_cast<Eigen::Index>(face_data_.size()), 3);
    for (size_t i = 0; i < face_data_.size(); ++i)
      for (int k = 0; k < 3; ++k) live_faces(static_cast<Eigen::Index>(i), k) = face_data_[i].v[k];
    adj = vertexAdjacency(nv, live_faces);
  }
  const Eigen::Index nnz = static_cast<Eigen::Index>(adj.neighbors.size()) + nv;
  Eigen::SparseMatrix<double>& L = laplacian_;
  L.resize(nv, nv);
  L.makeCompressed();
  L.resizeNonZeros(nnz);
  int* outer = L.outerIndexPtr();
  int* inner = L.innerIndexPtr();
  double* values = L.valuePtr();
  std::fill(values, values + nnz, 0.0);
  std::vector<int32_t> diag(static_cast<size_t>(nv));
  outer[0] = 0;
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
    outer[v + 1] = out;
  }
  adj = VertexAdjacency();  // release before the value pass
  auto at = [&](int32_t row, int32_t col) -> double& {
    const int* b = inner + outer[col];
    const int* e = inner + outer[col + 1];
    const int* it = std::lower_bound(b, e, row);
    FLEXI_ASSERT(it != e && *it == row, "Laplacian pattern misses an edge of a live face");
    return values[it - inner];
  };
  for (size_t i = 0; i < face_data_.size(); ++i) {
    const FaceData& fd = face_data_[i];
    for (int k = 0; k < 3; ++k) {
      const int32_t j = fd.v[(k + 1) % 3], l = fd.v[(k + 2) % 3];
      if (j == l) continue;  // a loop of an intrinsic triangulation: u_j − u_j = 0
      const double w = 0.5 * cot[3 * i + k];
      at(j, l) -= w;
      at(l, j) -= w;
      values[diag[j]] += w;
      values[diag[l]] += w;
    }
  }
}

CotanOperators& CotanOperators::operator=(CotanOperators&& other) noexcept {
  if (this == &other) return *this;
  num_vertices_ = other.num_vertices_;
  num_faces_ = other.num_faces_;
  triangulation_ = other.triangulation_;
  intrinsic_stats_ = other.intrinsic_stats_;
  laplacian_.swap(other.laplacian_);
  mass_ = std::move(other.mass_);
  face_data_ = std::move(other.face_data_);
  degenerate_ = std::move(other.degenerate_);
  live_ = std::move(other.live_);
  num_clamped_ = other.num_clamped_;
  mean_edge_ = other.mean_edge_;
  total_area_ = other.total_area_;
  return *this;
}

FaceVectors CotanOperators::gradient(const Eigen::Ref<const Eigen::VectorXd>& u) const {
  FLEXI_ASSERT(u.size() == num_vertices_, "gradient: u must have one value per vertex");
  FaceVectors g = FaceVectors::Zero(num_faces_, 3);
  for (const FaceData& fd : face_data_) {
    const double d0 = u[fd.v[0]] - u[fd.v[2]], d1 = u[fd.v[1]] - u[fd.v[2]];
    for (int d = 0; d < 3; ++d) g(fd.face, d) = d0 * fd.grad0[d] + d1 * fd.grad1[d];
  }
  return g;
}

Eigen::VectorXd CotanOperators::divergence(const FaceVectors& X) const {
  FLEXI_ASSERT(X.rows() == num_faces_, "divergence: X must have one row per face");
  Eigen::VectorXd div = Eigen::VectorXd::Zero(num_vertices_);
  for (const FaceData& fd : face_data_) {
    const double x0 = X(fd.face, 0), x1 = X(fd.face, 1), x2 = X(fd.face, 2);
    const double p0 = fd.area * (fd.grad0[0] * x0 + fd.grad0[1] * x1 + fd.grad0[2] * x2);
    const double p1 = fd.area * (fd.grad1[0] * x0 + fd.grad1[1] * x1 + fd.grad1[2] * x2);
    div[fd.v[0]] -= p0;
    div[fd.v[1]] -= p1;
    div[fd.v[2]] += p0 + p1;  // ∇φ_2 = −(∇φ_0 + ∇φ_1)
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
