#include "core/atlas/chart_parametrization.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <vector>

#include "core/atlas/chart_embedding.h"
#include "core/atlas/lscm.h"

namespace flexi {

namespace {

// Any orthonormal (ex, ey) with (ex, ey, n) right-handed, which keeps faces counter-clockwise.
void frameAround(const Eigen::Vector3d& n, Eigen::Vector3d& ex, Eigen::Vector3d& ey) {
  const Eigen::Vector3d helper = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  ex = n.cross(helper).normalized();
  ey = n.cross(ex);
}

// The chart's orthonormal plane when all its faces are coplanar (normals within ~1.4e-6 rad of
// their mean).
bool planarFrame(const ChartMesh& chart, Eigen::Vector3d& ex, Eigen::Vector3d& ey) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> normals(chart.faces.size());
  for (Eigen::Index i = 0; i < chart.tris.rows(); ++i) {
    const Eigen::Vector3d p0 = chart.positions.row(chart.tris(i, 0)).transpose();
    const Eigen::Vector3d c = (chart.positions.row(chart.tris(i, 1)).transpose() - p0)
                                  .cross(chart.positions.row(chart.tris(i, 2)).transpose() - p0);
    sum += c;
    normals[i] = c.normalized();
  }
  const Eigen::Vector3d n = sum.normalized();
  for (const Eigen::Vector3d& m : normals)
    if (!(m.dot(n) >= 1.0 - 1e-12)) return false;
  frameAround(n, ex, ey);
  return true;
}

// The plane of the chart's area-weighted mean normal; returns the smallest cosine between a face
// normal and that mean.
double meanFrame(const ChartMesh& chart, Eigen::Vector3d& ex, Eigen::Vector3d& ey) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  std::vector<Eigen::Vector3d> normals(static_cast<size_t>(chart.tris.rows()));
  for (Eigen::Index i = 0; i < chart.tris.rows(); ++i) {
    const Eigen::Vector3d p0 = chart.positions.row(chart.tris(i, 0)).transpose();
    normals[i] = (chart.positions.row(chart.tris(i, 1)).transpose() - p0)
                     .cross(chart.positions.row(chart.tris(i, 2)).transpose() - p0);
    sum += normals[i];
  }
  const Eigen::Vector3d n = sum.normalized();
  frameAround(n, ex, ey);
  double worst = 1.0;
  for (const Eigen::Vector3d& m : normals) worst = std::min(worst, m.normalized().dot(n));
  return worst;
}

// Orthogonal projection onto the plane (ex, ey): counter-clockwise faces stay so when their
// normals point to the side of ex × ey.
TexCoords project(const ChartMesh& chart, const Eigen::Vector3d& ex, const Eigen::Vector3d& ey) {
  TexCoords uv(chart.positions.rows(), 2);
  for (Eigen::Index v = 0; v < chart.positions.rows(); ++v)
    uv.row(v) << chart.positions.row(v).dot(ex.transpose()), chart.positions.row(v).dot(ey.transpose());
  return uv;
}

// One face on its own plane.
TexCoords singleFace(const ChartMesh& chart) {
  const Eigen::Vector3d p0 = chart.positions.row(chart.tris(0, 0)).transpose();
  const Eigen::Vector3d e1 = chart.positions.row(chart.tris(0, 1)).transpose() - p0;
  const Eigen::Vector3d e2 = chart.positions.row(chart.tris(0, 2)).transpose() - p0;
  const Eigen::Vector3d ex = e1.normalized();
  const Eigen::Vector3d ey = e1.cross(e2).normalized().cross(ex);
  TexCoords uv = TexCoords::Zero(chart.positions.rows(), 2);
  uv.row(chart.tris(0, 1)) << e1.norm(), 0.0;
  uv.row(chart.tris(0, 2)) << e2.dot(ex), e2.dot(ey);
  return uv;
}

bool embedded(const TexCoords& uv, const ChartMesh& chart) { return checkChartEmbedding(uv, chart.tris).isEmbedding(); }

}  // namespace

const char* toString(ChartFlattening method) {
  switch (method) {
    case ChartFlattening::kSingleFace:
      return "single face";
    case ChartFlattening::kPlanar:
      return "planar";
    case ChartFlattening::kLscm:
      return "LSCM";
    case ChartFlattening::kProjection:
      return "projection";
    case ChartFlattening::kFailed:
      break;
  }
  return "failed";
}

ChartParametrization parametrizeChart(const ChartMesh& chart) {
  ChartParametrization out;
  if (chart.tris.rows() == 0) return out;
  if (chart.tris.rows() == 1) {
    out.uv = singleFace(chart);
    out.method = ChartFlattening::kSingleFace;
    return out;
  }
  Eigen::Vector3d ex, ey;
  if (planarFrame(chart, ex, ey)) {
    TexCoords uv = project(chart, ex, ey);
    if (embedded(uv, chart)) {
      out.uv = std::move(uv);
      out.method = ChartFlattening::kPlanar;
    }
    return out;
  }
  Expected<TexCoords> uv = lscm(chart.positions, chart.tris);
  if (uv && embedded(*uv, chart)) {
    out.uv = std::move(uv).value();
    out.method = ChartFlattening::kLscm;
    return out;
  }
  if (meanFrame(chart, ex, ey) < 0.5) return out;  // a face tilted more than 60°
  TexCoords projected = project(chart, ex, ey);
  if (embedded(projected, chart)) {
    out.uv = std::move(projected);
    out.method = ChartFlattening::kProjection;
  }
  return out;
}

}  // namespace flexi
