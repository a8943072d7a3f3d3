#pragma once
// The per-vertex mapping document (protocol/schemas/mapping.schema.json), written by
// `flexistickers map` and served by the server.

#include <nlohmann/json.hpp>
#include <string>

#include "core/mapping/mapping.h"

namespace flexi::protocol {

struct MappingJsonOptions {
  bool cameras = false;            // include the per-vertex local cameras
  double distance_seconds = -1.0;  // time spent on geodesic distances; omitted when negative
  // Geodesic bound diagnostics (core/geodesic/heat_distance.h, DistanceBoundReport): fractions of
  // vertex/constraint pairs whose raw heat-method distance broke the straight-line or edge-graph
  // bound (by 0.5% / 1%, and by 10%) and was corrected to it; omitted when negative.
  double geodesic_bound_violations = -1.0;
  double geodesic_gross_violations = -1.0;
  std::string geodesic_warning;  // why the distances are unreliable on this mesh; omitted when empty
};

/// F(v) = +inf (no constraint reaches v) is written as null.
nlohmann::ordered_json toJson(const Mapping& mapping, const MappingJsonOptions& options = {});

}  // namespace flexi::protocol
