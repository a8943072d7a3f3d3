#pragma once
// The per-vertex mapping document (protocol/schemas/mapping.schema.json), written by
// `flexistickers map` and served by the server.

#include <nlohmann/json.hpp>

#include "core/mapping/mapping.h"

namespace flexi::protocol {

struct MappingJsonOptions {
  bool cameras = false;            // include the per-vertex local cameras
  double distance_seconds = -1.0;  // time spent on geodesic distances; omitted when negative
};

/// F(v) = +inf (no constraint reaches v) is written as null.
nlohmann::ordered_json toJson(const Mapping& mapping, const MappingJsonOptions& options = {});

}  // namespace flexi::protocol
