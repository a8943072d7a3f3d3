#include "core/geodesic/constraint_distances.h"

#include <cmath>
#include <limits>
#include <string>
#include <utility>

namespace flexi {

ConstraintDistances::ConstraintDistances(const HeatDistanceSolver& solver)
    : solver_(solver), columns_(solver.numVertices(), 0) {}

Status ConstraintDistances::check(const SurfacePoint& p, size_t index) const {
  const Status s = solver_.validate(p);
  if (!s.isOk()) return invalidArgument("source " + std::to_string(index) + ": " + s.message());
  return Status::ok();
}

Status ConstraintDistances::checkIndex(int i) const {
  if (i < 0 || i >= numSources())
    return invalidArgument("source index " + std::to_string(i) + " is outside [0, " + std::to_string(numSources()) +
                           ")");
  return Status::ok();
}

Status ConstraintDistances::setSources(std::vector<SurfacePoint> sources) {
  for (size_t i = 0; i < sources.size(); ++i) FLEXI_RETURN_IF_ERROR(check(sources[i], i));
  std::vector<DistanceBoundReport> reports;
  columns_ = solver_.distances(sources, &reports);
  reports_ = std::move(reports);
  sources_ = std::move(sources);
  return Status::ok();
}

Status ConstraintDistances::moveSource(int i, const SurfacePoint& source) {
  FLEXI_RETURN_IF_ERROR(checkIndex(i));
  FLEXI_RETURN_IF_ERROR(check(source, static_cast<size_t>(i)));
  std::vector<DistanceBoundReport> report;
  columns_.col(i) = solver_.distances({source}, &report).col(0);
  reports_[static_cast<size_t>(i)] = report[0];
  sources_[static_cast<size_t>(i)] = source;
  return Status::ok();
}

Status ConstraintDistances::addSource(const SurfacePoint& source) {
  FLEXI_RETURN_IF_ERROR(check(source, sources_.size()));
  std::vector<DistanceBoundReport> report;
  const Eigen::MatrixXd d = solver_.distances({source}, &report);
  columns_.conservativeResize(Eigen::NoChange, columns_.cols() + 1);
  columns_.col(columns_.cols() - 1) = d.col(0);
  reports_.push_back(report[0]);
  sources_.push_back(source);
  return Status::ok();
}

Status ConstraintDistances::removeSource(int i) {
  FLEXI_RETURN_IF_ERROR(checkIndex(i));
  const Eigen::Index n = columns_.cols();
  // Column-major storage: the later columns are one contiguous block; move it left by one.
  if (i + 1 < n) columns_.middleCols(i, n - i - 1) = columns_.rightCols(n - i - 1).eval();
  columns_.conservativeResize(Eigen::NoChange, n - 1);
  sources_.erase(sources_.begin() + i);
  reports_.erase(reports_.begin() + i);
  return Status::ok();
}

DistanceBoundReport ConstraintDistances::boundReport() const {
  DistanceBoundReport sum;
  for (const DistanceBoundReport& r : reports_) sum += r;
  return sum;
}

Eigen::VectorXd ConstraintDistances::distanceSum() const {
  const Eigen::Index nv = columns_.rows();
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(nv);
  std::vector<uint8_t> reached(static_cast<size_t>(nv), 0);
  for (Eigen::Index c = 0; c < columns_.cols(); ++c)
    for (Eigen::Index v = 0; v < nv; ++v) {
      const double d = columns_(v, c);
      if (std::isfinite(d)) {
        sum[v] += d;
        reached[static_cast<size_t>(v)] = 1;
      }
    }
  for (Eigen::Index v = 0; v < nv; ++v)
    if (!reached[static_cast<size_t>(v)]) sum[v] = std::numeric_limits<double>::infinity();
  return sum;
}

}  // namespace flexi
