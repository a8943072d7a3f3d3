#include "core/atlas/atlas.h"

#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <queue>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "core/atlas/chart_adjacency.h"
#include "core/atlas/chart_mesh.h"
#include "core/atlas/chart_packing.h"
#include "core/atlas/chart_parametrization.h"
#include "core/atlas/chart_segmentation.h"
#include "core/atlas/stretch.h"
#include "core/mesh/weld.h"
#include "core/raster/triangle_raster.h"

namespace flexi {

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

int32_t findRoot(std::vector<int32_t>& parent, int32_t x) {
  while (parent[x] != x) {
    parent[x] = parent[parent[x]];
    x = parent[x];
  }
  return x;
}

Status checkSize(int width, int height) {
  if (width < kMinAtlasSize || width > kMaxAtlasSize || height < kMinAtlasSize || height > kMaxAtlasSize)
    return invalidArgument("atlas size must be in [" + std::to_string(kMinAtlasSize) + ", " +
                           std::to_string(kMaxAtlasSize) + "] texels, got " + std::to_string(width) + " x " +
                           std::to_string(height));
  return Status::ok();
}

// Texels of a width x height atlas whose centre a face covers, each counted once.
int64_t coveredTexels(const TexCoords& uvs, const Triangles& face_uvs, int width, int height) {
  std::vector<uint8_t> seen(static_cast<size_t>(width) * height, 0);
  int64_t count = 0;
  for (Eigen::Index f = 0; f < face_uvs.rows(); ++f) {
    Eigen::Vector2d q[3];
    for (int k = 0; k < 3; ++k) q[k] = Eigen::Vector2d(uvs(face_uvs(f, k), 0) * width, uvs(face_uvs(f, k), 1) * height);
    rasterizeTriangle(q[0], q[1], q[2], width, height, [&](int i, int j, const Eigen::Vector3d&) {
      uint8_t& s = seen[static_cast<size_t>(j) * width + i];
      count += s == 0 ? 1 : 0;
      s = 1;
    });
  }
  return count;
}

// Twice the signed area of face f's UV triangle in texels.
double twiceUvArea(const TexCoords& uvs, const Triangles& face_uvs, Eigen::Index f, int width, int height) {
  const Eigen::Vector2d a(uvs(face_uvs(f, 0), 0) * width, uvs(face_uvs(f, 0), 1) * height);
  const Eigen::Vector2d b(uvs(face_uvs(f, 1), 0) * width, uvs(face_uvs(f, 1), 1) * height);
  const Eigen::Vector2d c(uvs(face_uvs(f, 2), 0) * width, uvs(face_uvs(f, 2), 1) * height);
  return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
}

// A chart whose parametrization is an embedding, scaled to the surface's area and turned to
// the y-down convention of the atlas.
struct FlatChart {
  ChartMesh chart;
  TexCoords uv;  // y down: faces clockwise
};

FlatChart flatten(ChartMesh chart, TexCoords uv) {
  double surface = 0.0, texture = 0.0;
  for (Eigen::Index i = 0; i < chart.tris.rows(); ++i) {
    const Eigen::Vector3d p0 = chart.positions.row(chart.tris(i, 0)).transpose();
    surface += 0.5 * (chart.positions.row(chart.tris(i, 1)).transpose() - p0)
                         .cross(chart.positions.row(chart.tris(i, 2)).transpose() - p0)
                         .norm();
    const Eigen::Vector2d a = uv.row(chart.tris(i, 0)).transpose(), b = uv.row(chart.tris(i, 1)).transpose(),
                          c = uv.row(chart.tris(i, 2)).transpose();
    texture += 0.5 * ((b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x()));
  }
  const double s = std::sqrt(surface / texture);
  FlatChart out{std::move(chart), TexCoords(uv.rows(), 2)};
  out.uv.col(0) = s * uv.col(0);
  out.uv.col(1) = -s * uv.col(1);
  return out;
}

// Parametrizes every set of faces (a chart), bisecting charts whose parametrization is not an
// embedding until each part is (a single face always is). Charts are independent: they are
// parametrized in parallel, in batches between which progress is reported (the callback is only
// ever called from this thread). The charts come out in the same order however the work is
// scheduled.
Expected<std::vector<FlatChart>> flattenCharts(ChartMeshBuilder& builder, std::vector<std::vector<int32_t>> work,
                                               const ProgressRange& progress) {
  int64_t total = 0, done = 0;
  for (const auto& w : work) total += static_cast<int64_t>(w.size());
  // A batch holds about this many faces (a few seconds of LSCM at most between two reports).
  constexpr int64_t kBatchFaces = 200'000;
  std::vector<FlatChart> out;
  while (!work.empty()) {
    std::vector<std::vector<int32_t>> next;
    for (size_t begin = 0; begin < work.size();) {
      size_t end = begin;
      int64_t faces = 0;
      while (end < work.size() && (end == begin || faces + static_cast<int64_t>(work[end].size()) <= kBatchFaces))
        faces += static_cast<int64_t>(work[end++].size());
      std::vector<ChartMesh> locals;
      locals.reserve(end - begin);
      for (size_t i = begin; i < end; ++i) locals.push_back(builder.build(std::move(work[i])));
      std::vector<TexCoords> uvs(locals.size());
      tbb::parallel_for(size_t{0}, locals.size(), [&](size_t i) { uvs[i] = parametrizeChart(locals[i]).uv; });
      for (size_t i = 0; i < locals.size(); ++i) {
        if (uvs[i].rows() > 0) {
          done += static_cast<int64_t>(locals[i].faces.size());
          out.push_back(flatten(std::move(locals[i]), std::move(uvs[i])));
        } else {
          auto halves = builder.bisect(locals[i].faces);
          next.push_back(std::move(halves.first));
          next.push_back(std::move(halves.second));
        }
      }
      FLEXI_RETURN_IF_ERROR(progress.check(total > 0 ? static_cast<float>(done) / static_cast<float>(total) : 1.0f));
      begin = end;
    }
    work = std::move(next);
  }
  return out;
}

// UV islands of a mesh's own layout: faces joined through edges whose endpoints have the same
// welded positions and bit-identical UV values. Returns the island per face (-1 where `skip`).
int32_t uvIslands(const Mesh& mesh, const WeldedMesh& welded, const std::vector<uint8_t>& skip,
                  Eigen::VectorXi& island) {
  const Eigen::Index nf = mesh.faces.rows();
  // Canonical id per distinct UV value.
  std::vector<int32_t> order(static_cast<size_t>(mesh.uvs.rows()));
  std::iota(order.begin(), order.end(), 0);
  auto less = [&](int32_t a, int32_t b) {
    return mesh.uvs(a, 0) < mesh.uvs(b, 0) || (mesh.uvs(a, 0) == mesh.uvs(b, 0) && mesh.uvs(a, 1) < mesh.uvs(b, 1));
  };
  std::sort(order.begin(), order.end(), less);
  std::vector<int32_t> uv_id(order.size());
  for (size_t i = 0, id = 0; i < order.size(); ++i) {
    if (i > 0 && less(order[i - 1], order[i])) ++id;
    uv_id[order[i]] = static_cast<int32_t>(id);
  }
  struct Key {
    int32_t lo, hi, uv_lo, uv_hi, face;
  };
  std::vector<Key> keys;
  keys.reserve(static_cast<size_t>(3 * nf));
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (skip[f]) continue;
    for (int k = 0; k < 3; ++k) {
      const int k1 = (k + 1) % 3;
      int32_t a = welded.faces(f, k), b = welded.faces(f, k1);
      int32_t ua = uv_id[mesh.face_uvs(f, k)], ub = uv_id[mesh.face_uvs(f, k1)];
      if (a > b) {
        std::swap(a, b);
        std::swap(ua, ub);
      }
      keys.push_back({a, b, ua, ub, static_cast<int32_t>(f)});
    }
  }
  auto tie = [](const Key& k) { return std::make_tuple(k.lo, k.hi, k.uv_lo, k.uv_hi); };
  std::sort(keys.begin(), keys.end(), [&](const Key& x, const Key& y) { return tie(x) < tie(y); });
  std::vector<int32_t> parent(static_cast<size_t>(nf));
  std::iota(parent.begin(), parent.end(), 0);
  for (size_t i = 1; i < keys.size(); ++i)
    if (tie(keys[i]) == tie(keys[i - 1])) {
      const int32_t x = findRoot(parent, keys[i].face), y = findRoot(parent, keys[i - 1].face);
      if (x != y) parent[std::max(x, y)] = std::min(x, y);
    }
  island = Eigen::VectorXi::Constant(nf, -1);
  std::vector<int32_t> id_of_root(static_cast<size_t>(nf), -1);
  int32_t count = 0;
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (skip[f]) continue;
    const int32_t r = findRoot(parent, static_cast<int32_t>(f));
    if (id_of_root[r] < 0) id_of_root[r] = count++;
    island[f] = id_of_root[r];
  }
  return count;
}

}  // namespace

Expected<Atlas> atlasFromMeshUVs(const Mesh& mesh, int width, int height) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  return atlasFromMeshUVs(mesh, width, height, weldByPosition(mesh));
}

Expected<Atlas> atlasFromMeshUVs(const Mesh& mesh, int width, int height, const WeldedMesh& welded) {
  const Clock::time_point start = Clock::now();
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  FLEXI_RETURN_IF_ERROR(checkSize(width, height));
  if (!mesh.hasUVs()) return invalidArgument("the mesh has no UVs");
  Atlas atlas;
  atlas.width = width;
  atlas.height = height;
  atlas.uvs = mesh.uvs;
  atlas.face_uvs = mesh.face_uvs;
  const Eigen::Index nf = mesh.faces.rows();
  std::vector<uint8_t> degenerate(static_cast<size_t>(nf), 0), no_uv_area(static_cast<size_t>(nf), 0);
  for (Eigen::Index f = 0; f < nf; ++f) {
    degenerate[f] = isDegenerateFace(welded.positions.row(welded.faces(f, 0)).transpose(),
                                     welded.positions.row(welded.faces(f, 1)).transpose(),
                                     welded.positions.row(welded.faces(f, 2)).transpose());
    no_uv_area[f] = degenerate[f] || twiceUvArea(atlas.uvs, atlas.face_uvs, f, width, height) == 0.0;
  }
  atlas.stats.charts = uvIslands(mesh, welded, degenerate, atlas.chart);
  atlas.stats.degenerate_faces = static_cast<int>(std::count(no_uv_area.begin(), no_uv_area.end(), uint8_t{1}));
  std::vector<double> orientation(static_cast<size_t>(atlas.stats.charts), 0.0);
  for (Eigen::Index f = 0; f < nf; ++f)
    if (atlas.chart[f] >= 0) orientation[atlas.chart[f]] += twiceUvArea(atlas.uvs, atlas.face_uvs, f, width, height);
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (no_uv_area[f]) continue;
    const double a = twiceUvArea(atlas.uvs, atlas.face_uvs, f, width, height);
    if ((a > 0.0) != (orientation[atlas.chart[f]] > 0.0)) ++atlas.stats.flipped_faces;
  }
  const StretchMetrics stretch =
      textureStretch(mesh.positions, mesh.faces, atlas.uvs, atlas.face_uvs, width, height, &no_uv_area);
  atlas.stats.stretch_l2 = stretch.l2;
  atlas.stats.stretch_linf = stretch.linf;
  atlas.stats.utilization =
      static_cast<double>(coveredTexels(atlas.uvs, atlas.face_uvs, width, height)) / (double(width) * height);
  atlas.stats.generated = false;
  atlas.stats.seconds = secondsSince(start);
  return atlas;
}

Expected<Atlas> generateAtlas(const Mesh& mesh, const AtlasOptions& options) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  return generateAtlas(mesh, options, weldByPosition(mesh));
}

Expected<Atlas> generateAtlas(const Mesh& mesh, const AtlasOptions& options, const WeldedMesh& welded) {
  const Clock::time_point start = Clock::now();
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  FLEXI_RETURN_IF_ERROR(checkSize(options.size, options.size));
  if (options.gutter < 0 || options.gutter > 64)
    return invalidArgument("gutter must be in [0, 64] texels, got " + std::to_string(options.gutter));
  const ProgressRange progress(&options.progress, 0.0f, 1.0f);
  FLEXI_RETURN_IF_ERROR(progress.check(0.0f));

  const ChartAdjacency adjacency = buildChartAdjacency(welded.positions, welded.faces);
  ChartSegmentationOptions seg_options;
  seg_options.max_cone_angle_deg = options.max_chart_cone_deg;
  seg_options.relaxation_iterations = options.relaxation_iterations;
  seg_options.compactness_weight = options.compactness_weight;
  const ProgressRange seg_progress = progress.sub(0.0f, 0.25f);
  if (options.progress) seg_options.progress = [&](float f) { return seg_progress.report(f); };
  FLEXI_ASSIGN_OR_RETURN(const ChartSegmentation segmentation,
                         segmentCharts(welded.positions, welded.faces, adjacency, seg_options));

  std::vector<std::vector<int32_t>> work(static_cast<size_t>(segmentation.num_charts));
  for (Eigen::Index f = 0; f < segmentation.chart.size(); ++f)
    if (segmentation.chart[f] >= 0) work[segmentation.chart[f]].push_back(static_cast<int32_t>(f));
  ChartMeshBuilder builder(welded, adjacency);
  FLEXI_ASSIGN_OR_RETURN(std::vector<FlatChart> flat,
                         flattenCharts(builder, std::move(work), progress.sub(0.25f, 0.6f)));

  ChartPackingOptions pack_options;
  pack_options.width = options.size;
  pack_options.height = options.size;
  pack_options.gutter = options.gutter;
  pack_options.rotate = options.rotate_charts;
  ChartPacking packing;
  for (int round = 0;; ++round) {
    std::vector<PackingChart> charts(flat.size());
    for (size_t c = 0; c < flat.size(); ++c) charts[c] = {flat[c].uv, flat[c].chart.tris};
    const ProgressRange pack_progress = progress.sub(0.6f + 0.3f * (1.0f - std::pow(0.5f, float(round))),
                                                     0.6f + 0.3f * (1.0f - std::pow(0.5f, float(round + 1))));
    pack_options.progress = nullptr;
    if (options.progress) pack_options.progress = [&](float f) { return pack_progress.report(f); };
    FLEXI_ASSIGN_OR_RETURN(packing, packCharts(charts, pack_options));
    if (packing.self_overlapping.empty()) break;
    // Charts that cover a texel twice at this scale (boundaries closer than the rasterizer's
    // snapping) are bisected and flattened again.
    std::vector<uint8_t> replace(flat.size(), 0);
    for (int32_t c : packing.self_overlapping) replace[c] = 1;
    std::vector<FlatChart> next;
    std::vector<std::vector<int32_t>> redo;
    for (size_t c = 0; c < flat.size(); ++c) {
      if (!replace[c]) {
        next.push_back(std::move(flat[c]));
        continue;
      }
      auto halves = builder.bisect(flat[c].chart.faces);
      redo.push_back(std::move(halves.first));
      redo.push_back(std::move(halves.second));
    }
    FLEXI_ASSIGN_OR_RETURN(std::vector<FlatChart> again,
                           flattenCharts(builder, std::move(redo), ProgressRange(nullptr, 0, 0)));
    for (FlatChart& c : again) next.push_back(std::move(c));
    flat = std::move(next);
  }

  Atlas atlas;
  atlas.width = options.size;
  atlas.height = options.size;
  const Eigen::Index nf = mesh.faces.rows();
  int64_t rows = 0;
  for (const FlatChart& c : flat) rows += c.uv.rows();
  atlas.uvs.resize(rows, 2);
  atlas.face_uvs = Triangles::Constant(nf, 3, -1);
  atlas.chart = Eigen::VectorXi::Constant(nf, -1);
  std::vector<int32_t> row_of_welded(static_cast<size_t>(welded.numVertices()), -1);
  int32_t base = 0;
  for (size_t c = 0; c < flat.size(); ++c) {
    const FlatChart& fc = flat[c];
    atlas.uvs.middleRows(base, packing.uv[c].rows()) = packing.uv[c];
    for (size_t i = 0; i < fc.chart.faces.size(); ++i) {
      const int32_t f = fc.chart.faces[i];
      atlas.chart[f] = static_cast<int>(c);
      for (int k = 0; k < 3; ++k) {
        const int32_t row = base + fc.chart.tris(static_cast<Eigen::Index>(i), k);
        atlas.face_uvs(f, k) = row;
        int32_t& r = row_of_welded[welded.faces(f, k)];
        if (r < 0) r = row;
      }
    }
    base += static_cast<int32_t>(fc.uv.rows());
  }
  // Degenerate faces collapse onto a chart vertex at one of their corners, else onto the first
  // chart vertex (inside the layout), else (no chart at all) onto the atlas origin.
  std::vector<uint8_t> degenerate(static_cast<size_t>(nf), 0);
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (atlas.chart[f] >= 0) continue;
    degenerate[f] = 1;
    int32_t row = -1;
    for (int k = 0; k < 3 && row < 0; ++k) row = row_of_welded[welded.faces(f, k)];
    if (row < 0 && rows == 0) {
      atlas.uvs.conservativeResize(1, 2);
      atlas.uvs.setZero();
      rows = 1;
    }
    atlas.face_uvs.row(f).setConstant(row < 0 ? 0 : row);
  }

  AtlasStats& stats = atlas.stats;
  stats.generated = true;
  stats.charts = static_cast<int>(flat.size());
  stats.degenerate_faces = static_cast<int>(std::count(degenerate.begin(), degenerate.end(), uint8_t{1}));
  stats.utilization = static_cast<double>(packing.covered_texels) / (double(atlas.width) * atlas.height);
  for (Eigen::Index f = 0; f < nf; ++f)
    if (!degenerate[f] && !(twiceUvArea(atlas.uvs, atlas.face_uvs, f, atlas.width, atlas.height) < 0.0))
      ++stats.flipped_faces;
  const StretchMetrics stretch =
      textureStretch(mesh.positions, mesh.faces, atlas.uvs, atlas.face_uvs, atlas.width, atlas.height, &degenerate);
  stats.stretch_l2 = stretch.l2;
  stats.stretch_linf = stretch.linf;
  FLEXI_RETURN_IF_ERROR(progress.check(1.0f));
  stats.seconds = secondsSince(start);
  return atlas;
}

Expected<Atlas> makeAtlas(const Mesh& mesh, const AtlasOptions& options) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  return makeAtlas(mesh, options, weldByPosition(mesh));
}

Expected<Atlas> makeAtlas(const Mesh& mesh, const AtlasOptions& options, const WeldedMesh& welded) {
  if (options.use_mesh_uvs && mesh.hasUVs()) {
    FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
    bool inside = true;
    for (Eigen::Index f = 0; f < mesh.face_uvs.rows() && inside; ++f)
      for (int k = 0; k < 3; ++k) {
        const auto uv = mesh.uvs.row(mesh.face_uvs(f, k));
        inside = inside && uv.x() >= 0.0 && uv.x() <= 1.0 && uv.y() >= 0.0 && uv.y() <= 1.0;
      }
    if (inside) {
      FLEXI_ASSIGN_OR_RETURN(Atlas atlas, atlasFromMeshUVs(mesh, options.size, options.size, welded));
      if (options.progress && !options.progress(1.0f)) return atlasCancelled();
      return atlas;
    }
  }
  return generateAtlas(mesh, options, welded);
}

}  // namespace flexi
