#pragma once
// The constraint-set document (protocol/schemas/constraints.schema.json): parsing with precise
// error messages, validation against a mesh, and serialization.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/common/status.h"
#include "core/mapping/constraint.h"

namespace flexi::protocol {

struct ConstraintSet {
  std::optional<MappingMode> mode;  // absent: the caller's default (the CLI uses similarity)
  std::vector<Constraint> constraints;
  std::vector<std::string> ids;  // one per constraint; "" where the document gave none
};

/// Parses and checks a document: JSON syntax, every field's type and range, unknown fields,
/// barycentric coordinates in [0, 1] summing to 1 within 1e-6, finite image coordinates,
/// unique ids. Errors name the field: `constraints[1].mesh.bary: expected an array of 3 numbers`.
Expected<ConstraintSet> parseConstraintSet(std::string_view json_text);
/// The same from an already parsed value (the server's WebSocket messages embed constraints).
Expected<ConstraintSet> constraintSetFromJson(const nlohmann::json& doc);
/// Reads and parses a file; errors are prefixed with the path.
Expected<ConstraintSet> readConstraintSet(const std::string& path);

/// One constraint object (`{"mesh": ..., "image": ...}`); `where` prefixes error messages.
Expected<Constraint> constraintFromJson(const nlohmann::json& value, const std::string& where,
                                        std::string* id = nullptr);

/// Checks that every mesh point exists in a mesh of this size.
Status validateAgainstMesh(const ConstraintSet& set, int32_t num_vertices, int32_t num_faces);

nlohmann::json toJson(const Constraint& c, const std::string& id = "");
nlohmann::json toJson(const ConstraintSet& set);

}  // namespace flexi::protocol
