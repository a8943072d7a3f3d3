#pragma once
// The per-constraint geodesic distance columns the interactive editor keeps: one column of
// heat-method distances per constraint point, recomputed only for the constraints an edit
// touches (moving a constraint on the mesh re-solves one column, not n).
//
//   HeatDistanceSolver heat = *HeatDistanceSolver::create(welded.positions, welded.faces);
//   ConstraintDistances d(heat);
//   d.setSources(points);        // all columns in one multi-right-hand-side solve
//   d.moveSource(3, new_point);  // column 3 only; the other columns are untouched
//   Eigen::VectorXd F = d.distanceSum();  // paper §5: F(v) = Σ_i D(v, p_i)
//
// Sources are SurfacePoints on the welded mesh the solver was built on. Distances have the
// solver's units (divided by the bounding-box diagonal by default) and are +infinity at vertices
// in components a source does not reach (see core/geodesic/heat_distance.h). Each column keeps
// its DistanceBoundReport (how far the raw heat-method values were from the straight-line and
// edge-graph bounds), so boundReport() tells whether the mesh gave trustworthy geodesics.
//
// Thread-safety: not thread-safe; one instance per editing session, used from one thread at a
// time. Several instances may share one solver concurrently.

#include <Eigen/Core>
#include <vector>

#include "core/common/status.h"
#include "core/geodesic/heat_distance.h"
#include "core/mesh/surface_point.h"

namespace flexi {

class ConstraintDistances {
 public:
  /// Keeps a handle to `solver` (a cheap copy sharing its factorization; the original may be
  /// destroyed). Starts with no sources: columns() is #V by 0.
  explicit ConstraintDistances(const HeatDistanceSolver& solver);

  /// Replaces all sources and solves every column together. On error (the message names the
  /// offending source and field, e.g. "source 2: bary[1] = -0.5 is negative") nothing changes.
  Status setSources(std::vector<SurfacePoint> sources);
  /// Replaces source i and recomputes column i only; the other columns stay bit-identical.
  Status moveSource(int i, const SurfacePoint& source);
  /// Appends a source and its column.
  Status addSource(const SurfacePoint& source);
  /// Removes source i and its column; later sources shift down by one.
  Status removeSource(int i);

  int numSources() const { return static_cast<int>(sources_.size()); }
  const std::vector<SurfacePoint>& sources() const { return sources_; }
  /// #V by numSources(): column i is the distance from source i to every vertex.
  const Eigen::MatrixXd& columns() const { return columns_; }
  /// Column i's report (see HeatDistanceSolver::distances).
  const DistanceBoundReport& columnReport(int i) const { return reports_[static_cast<size_t>(i)]; }
  /// The sum of the column reports.
  DistanceBoundReport boundReport() const;
  /// #V: F(v) = Σ_i D(v, p_i) over the sources that reach v (finite D); +infinity where no source
  /// reaches v, and everywhere when there are no sources.
  Eigen::VectorXd distanceSum() const;
  const HeatDistanceSolver& solver() const { return solver_; }

 private:
  Status check(const SurfacePoint& p, size_t index) const;
  Status checkIndex(int i) const;

  HeatDistanceSolver solver_;
  std::vector<SurfacePoint> sources_;
  Eigen::MatrixXd columns_;
  std::vector<DistanceBoundReport> reports_;  // one per column
};

}  // namespace flexi
