#include "protocol/constraints_json.h"

#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "core/common/json_parse.h"
#include "protocol/edit.h"

namespace flexi::protocol {

using nlohmann::json;

namespace {

Status fieldError(const std::string& where, const std::string& what) { return invalidArgument(where + ": " + what); }

Status checkKnownFields(const json& obj, const std::string& where, std::initializer_list<const char*> known) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    bool ok = false;
    for (const char* k : known) ok = ok || it.key() == k;
    if (!ok) return fieldError(where, "unknown field \"" + it.key() + "\"");
  }
  return Status::ok();
}

// A JSON integer >= 0 that fits int32 (also accepts 3.0, which JSON does not distinguish from 3).
bool readIndex(const json& v, int32_t* out) {
  if (v.is_number_unsigned() || v.is_number_integer()) {
    const auto i = v.get<int64_t>();
    if (i < 0 || i > std::numeric_limits<int32_t>::max()) return false;
    *out = static_cast<int32_t>(i);
    return true;
  }
  if (v.is_number_float()) {
    const double d = v.get<double>();
    if (!(d >= 0) || d != std::floor(d) || d > std::numeric_limits<int32_t>::max()) return false;
    *out = static_cast<int32_t>(d);
    return true;
  }
  return false;
}

Expected<SurfacePoint> meshPointFromJson(const json& m, const std::string& where) {
  const std::string shape = "expected either {\"vertex\"} or {\"face\", \"bary\"}";
  if (!m.is_object()) return fieldError(where, shape);
  const bool has_vertex = m.contains("vertex"), has_face = m.contains("face") || m.contains("bary");
  if (has_vertex == has_face) return fieldError(where, shape);
  if (has_vertex) {
    FLEXI_RETURN_IF_ERROR(checkKnownFields(m, where, {"vertex"}));
    int32_t v;
    if (!readIndex(m["vertex"], &v))
      return fieldError(where + ".vertex", "expected a non-negative integer, got " + m["vertex"].dump());
    return SurfacePoint::atVertex(v);
  }
  FLEXI_RETURN_IF_ERROR(checkKnownFields(m, where, {"face", "bary"}));
  if (!m.contains("face")) return fieldError(where + ".face", "required field missing");
  if (!m.contains("bary")) return fieldError(where + ".bary", "required field missing");
  int32_t f;
  if (!readIndex(m["face"], &f))
    return fieldError(where + ".face", "expected a non-negative integer, got " + m["face"].dump());
  const json& b = m["bary"];
  if (!b.is_array() || b.size() != 3 || !b[0].is_number() || !b[1].is_number() || !b[2].is_number())
    return fieldError(where + ".bary", "expected an array of 3 numbers, got " + b.dump());
  Eigen::Vector3d bary(b[0].get<double>(), b[1].get<double>(), b[2].get<double>());
  if (!bary.allFinite()) return fieldError(where + ".bary", "expected finite numbers");
  for (int k = 0; k < 3; ++k)
    if (bary[k] < -1e-9 || bary[k] > 1 + 1e-9)
      return fieldError(where + ".bary[" + std::to_string(k) + "]", "must lie in [0, 1], got " + b[k].dump());
  const double sum = bary.sum();
  if (std::abs(sum - 1.0) > 1e-6) {
    std::ostringstream os;
    os << "must sum to 1 (within 1e-6), got " << sum;
    return fieldError(where + ".bary", os.str());
  }
  return SurfacePoint::inFace(f, normalizedBary(bary));
}

}  // namespace

Expected<Constraint> constraintFromJson(const json& c, const std::string& where, std::string* id) {
  if (!c.is_object()) return fieldError(where, "expected an object {\"mesh\": ..., \"image\": [x, y]}");
  FLEXI_RETURN_IF_ERROR(checkKnownFields(c, where, {"id", "mesh", "image"}));
  if (!c.contains("mesh")) return fieldError(where + ".mesh", "required field missing");
  if (!c.contains("image")) return fieldError(where + ".image", "required field missing");
  Constraint out;
  FLEXI_ASSIGN_OR_RETURN(out.mesh, meshPointFromJson(c["mesh"], where + ".mesh"));
  const json& im = c["image"];
  if (!im.is_array() || im.size() != 2 || !im[0].is_number() || !im[1].is_number())
    return fieldError(where + ".image", "expected an array [x, y] of 2 numbers, got " + im.dump());
  out.image = Eigen::Vector2d(im[0].get<double>(), im[1].get<double>());
  if (!out.image.allFinite()) return fieldError(where + ".image", "expected finite numbers");
  if (c.contains("id")) {
    const json& j = c["id"];
    if (!j.is_string() || j.get<std::string>().empty() || j.get<std::string>().size() > 64)
      return fieldError(where + ".id", "expected a string of 1 to 64 characters");
    if (id) *id = j.get<std::string>();
  } else if (id) {
    id->clear();
  }
  return out;
}

Expected<ConstraintSet> constraintSetFromJson(const json& doc) {
  if (!doc.is_object()) return invalidArgument("expected a JSON object with a \"constraints\" array");
  FLEXI_RETURN_IF_ERROR(checkKnownFields(doc, "document", {"mode", "constraints"}));
  ConstraintSet set;
  if (doc.contains("mode")) {
    auto mode = parseMappingMode(doc["mode"].is_string() ? doc["mode"].get<std::string>() : doc["mode"].dump());
    if (!mode) return fieldError("mode", mode.status().message());
    set.mode = *mode;
  }
  if (!doc.contains("constraints")) return fieldError("constraints", "required field missing");
  const json& arr = doc["constraints"];
  if (!arr.is_array()) return fieldError("constraints", "expected an array");
  if (arr.size() > 10000)
    return fieldError("constraints", "at most 10000 constraints, got " + std::to_string(arr.size()));
  std::set<std::string> seen;
  for (size_t i = 0; i < arr.size(); ++i) {
    const std::string where = "constraints[" + std::to_string(i) + "]";
    std::string id;
    FLEXI_ASSIGN_OR_RETURN(Constraint c, constraintFromJson(arr[i], where, &id));
    if (!id.empty() && !seen.insert(id).second) return fieldError(where + ".id", "duplicate id \"" + id + "\"");
    set.constraints.push_back(c);
    set.ids.push_back(id);
  }
  return set;
}

Expected<ConstraintSet> parseConstraintSet(std::string_view text) {
  // Depth-limited, duplicate keys refused (core/common/json_parse.h).
  FLEXI_ASSIGN_OR_RETURN(const json doc, parseJson(text));
  return constraintSetFromJson(doc);
}

Expected<ConstraintSet> readConstraintSet(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return ioError(path + ": cannot open constraints file");
  std::ostringstream ss;
  ss << in.rdbuf();
  auto set = parseConstraintSet(ss.str());
  if (!set) return Status(set.status().code(), path + ": " + set.status().message());
  return set;
}

Eigen::Vector3d normalizedBary(const Eigen::Vector3d& bary) { return bary.cwiseMax(0.0) / bary.cwiseMax(0.0).sum(); }

Status validateAgainstMesh(const ConstraintSet& set, int32_t num_vertices, int32_t num_faces) {
  for (size_t i = 0; i < set.constraints.size(); ++i) {
    const SurfacePoint& p = set.constraints[i].mesh;
    const std::string where = "constraints[" + std::to_string(i) + "].mesh";
    if (p.isVertex() && p.vertex >= num_vertices)
      return fieldError(where + ".vertex", "vertex " + std::to_string(p.vertex) + " does not exist (the mesh has " +
                                               std::to_string(num_vertices) + " vertices)");
    if (!p.isVertex() && (p.face < 0 || p.face >= num_faces))
      return fieldError(where + ".face", "face " + std::to_string(p.face) + " does not exist (the mesh has " +
                                             std::to_string(num_faces) + " triangles)");
  }
  return Status::ok();
}

json toJson(const Constraint& c, const std::string& id) {
  json out;
  if (!id.empty()) out["id"] = id;
  if (c.mesh.isVertex())
    out["mesh"] = {{"vertex", c.mesh.vertex}};
  else
    out["mesh"] = {{"face", c.mesh.face}, {"bary", {c.mesh.bary[0], c.mesh.bary[1], c.mesh.bary[2]}}};
  out["image"] = {c.image[0], c.image[1]};
  return out;
}

json toJson(const ConstraintSet& set) {
  json out;
  if (set.mode) out["mode"] = toString(*set.mode);
  out["constraints"] = json::array();
  for (size_t i = 0; i < set.constraints.size(); ++i)
    out["constraints"].push_back(toJson(set.constraints[i], i < set.ids.size() ? set.ids[i] : ""));
  return out;
}

}  // namespace flexi::protocol
