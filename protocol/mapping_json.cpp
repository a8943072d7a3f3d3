#include "protocol/mapping_json.h"

#include <cmath>

namespace flexi::protocol {

nlohmann::ordered_json toJson(const Mapping& m, const MappingJsonOptions& options) {
  using json = nlohmann::ordered_json;
  json vertices = json::array(), fsum = json::array();
  for (Eigen::Index v = 0; v < m.image.rows(); ++v) vertices.push_back({m.image(v, 0), m.image(v, 1)});
  for (Eigen::Index v = 0; v < m.distance_sum.size(); ++v) {
    const double f = m.distance_sum[v];
    fsum.push_back(std::isfinite(f) ? json(f) : json(nullptr));
  }
  const MappingStats& s = m.stats;
  json stats = {{"constraints", s.num_constraints},
                {"seconds", s.seconds},
                {"unreachableVertices", s.unreachable_vertices},
                {"constraintErrorMax", s.constraint_error_max},
                {"constraintErrorRms", s.constraint_error_rms}};
  if (options.distance_seconds >= 0) stats["distanceSeconds"] = options.distance_seconds;
  if (options.geodesic_bound_violations >= 0) stats["geodesicBoundViolations"] = options.geodesic_bound_violations;
  if (options.geodesic_gross_violations >= 0) stats["geodesicGrossViolations"] = options.geodesic_gross_violations;
  if (!options.geodesic_warning.empty()) stats["geodesicWarning"] = options.geodesic_warning;
  if (m.mode == MappingMode::kSimilarity) {
    stats["seedVertex"] = index(s.seed_vertex);
    stats["iterationsTotal"] = s.iterations_total;
    stats["iterationsMax"] = s.iterations_max;
    stats["iterationsMean"] = s.iterations_mean;
    stats["notConverged"] = s.not_converged;
  }
  // What chose or refused the cameras, and each constraint's leave-one-out error (a mis-click
  // stands out): null where a value is not defined.
  auto number = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  stats["modeUsed"] = toString(s.mode_used);
  if (!s.perspective_fallback.empty()) stats["perspectiveFallback"] = s.perspective_fallback;
  if (!s.leave_one_out_rms.empty()) {
    json loo = json::object();
    for (const auto& [mode, rms] : s.leave_one_out_rms) loo[toString(mode)] = number(rms);
    stats["leaveOneOutRms"] = std::move(loo);
  }
  json residuals = json::array();
  for (double r : s.constraint_residuals) residuals.push_back(number(r));
  stats["constraintResiduals"] = std::move(residuals);
  json out = {{"mode", toString(m.mode)}, {"vertices", std::move(vertices)}, {"distanceSum", std::move(fsum)}};
  if (options.cameras) {
    json cams = json::array();
    for (const LocalCamera& c : m.cameras)
      cams.push_back({c.M(0, 0), c.M(0, 1), c.M(0, 2), c.M(1, 0), c.M(1, 1), c.M(1, 2), c.c[0], c.c[1]});
    out["cameras"] = std::move(cams);
  }
  out["stats"] = std::move(stats);
  return out;
}

}  // namespace flexi::protocol
