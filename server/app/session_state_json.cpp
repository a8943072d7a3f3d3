#include "server/app/session_state_json.h"

#include <cstdint>
#include <unordered_map>

#include "core/common/json_parse.h"
#include "protocol/constraints_json.h"
#include "protocol/edit_json.h"

namespace flexi::server {

using nlohmann::json;

Expected<EditOutcome> applyEdit(const SessionState& state, const json& edit, const MeshSize& mesh,
                                const SessionLimits& limits) {
  FLEXI_ASSIGN_OR_RETURN(const protocol::Edit decoded, protocol::editFromJson(edit));
  return applyEdit(state, decoded.op, mesh, limits);
}

namespace {
// A sticker's fields as the stored state spells them; `constraints` is what the caller makes of
// its constraints (the constraints themselves in a state, their indexes in a snapshot's table).
json stickerJson(const StickerSpec& s, json constraints) {
  return {{"id", s.id},
          {"name", s.name},
          {"image", s.image},
          {"mask", s.mask.empty() ? json(nullptr) : json(s.mask)},
          {"mode", toString(s.mode)},
          {"dbuffer", s.use_dbuffer},
          {"local_cull", s.local.enabled},
          {"cull_cos", s.local.min_cos},
          {"constraints", std::move(constraints)}};
}
}  // namespace

json toJson(const SessionState& state) {
  json stickers = json::array();
  for (const StickerSpec& s : state.stickers) {
    json cs = json::array();
    for (const ConstraintSpec& c : s.constraints) cs.push_back(protocol::toJson(c.constraint, c.id));
    stickers.push_back(stickerJson(s, std::move(cs)));
  }
  return {{"stickers", std::move(stickers)}, {"next_id", state.next_id}};
}

Expected<SessionState> sessionStateFromJson(const json& value) {
  if (!value.is_object() || !value.contains("stickers") || !value["stickers"].is_array())
    return parseError("session state: expected {\"stickers\": [...], \"next_id\": N}");
  SessionState s;
  if (!value.contains("next_id") || !value["next_id"].is_number_integer())
    return parseError("session state: next_id: expected an integer");
  s.next_id = value["next_id"].get<int64_t>();
  for (const json& x : value["stickers"]) {
    StickerSpec sticker;
    if (!x.is_object() || !x.contains("id") || !x["id"].is_string() || !x.contains("image") || !x["image"].is_string())
      return parseError("session state: a sticker needs a string id and image");
    sticker.id = x["id"].get<std::string>();
    sticker.image = x["image"].get<std::string>();
    auto options = protocol::stickerOptionsFromJson(x);  // its other fields are read here
    if (!options) return parseError("session state: " + options.status().message());
    applyStickerOptions(*options, sticker);
    if (x.contains("constraints")) {
      if (!x["constraints"].is_array()) return parseError("session state: constraints: expected an array");
      for (const json& c : x["constraints"]) {
        ConstraintSpec spec;
        auto parsed = protocol::constraintFromJson(c, "session state: constraint", &spec.id);
        if (!parsed) return parsed.status();
        spec.constraint = *parsed;
        sticker.constraints.push_back(std::move(spec));
      }
    }
    s.stickers.push_back(std::move(sticker));
  }
  return s;
}

// ---- Snapshots ------------------------------------------------------------------------------------
//
// {"v": 1, "revision": R, "cursor": C, "merge_key": K,
//  "constraints": [{"id", "mesh", "image"}, ...],                 each distinct constraint once
//  "stickers": [{"id", "name", "image", "mask", "mode", "dbuffer", "local_cull", "cull_cos",
//                "constraints": [index into "constraints", ...]}, ...],   each distinct sticker once
//  "states": [{"next_id": N, "stickers": [index into "stickers", ...]}, ...],   oldest first
//  "requests": [[request id, revision, created id], ...]}                         oldest first
// Nesting depth 5 (constraints / item / mesh / bary); parsed with a limit of kSnapshotMaxDepth.

namespace {

constexpr int kSnapshotMaxDepth = 8;

Status snapshotError(const std::string& what) { return parseError("history snapshot: " + what); }

// Index of `value` in `table`, adding it when new (distinct by its serialized text).
size_t intern(std::unordered_map<std::string, size_t>& index, json& table, json value) {
  auto [it, fresh] = index.emplace(value.dump(), table.size());
  if (fresh) table.push_back(std::move(value));
  return it->second;
}

Expected<uint64_t> unsignedField(const json& obj, const char* name, const std::string& where) {
  auto it = obj.find(name);
  if (it == obj.end() || !it->is_number_unsigned())
    return snapshotError(where + name + ": expected an unsigned integer");
  return it->get<uint64_t>();
}

Expected<const json*> arrayField(const json& obj, const char* name, const std::string& where) {
  auto it = obj.find(name);
  if (it == obj.end() || !it->is_array()) return snapshotError(where + name + ": expected an array");
  return &*it;
}

// A table index: an unsigned integer below `size`.
Expected<size_t> tableIndex(const json& v, size_t size, const std::string& where) {
  if (!v.is_number_unsigned() || v.get<uint64_t>() >= size)
    return snapshotError(where + ": expected an index below " + std::to_string(size) + ", got " + v.dump());
  return static_cast<size_t>(v.get<uint64_t>());
}

// A constraint as toJson wrote it, exactly: the protocol's parser checks it, but it renormalizes
// barycentric coordinates, which may move them by an ulp; the stored ones are already what the
// edit made, so they are taken as written.
Expected<ConstraintSpec> snapshotConstraint(const json& c, const std::string& where) {
  ConstraintSpec spec;
  auto parsed = protocol::constraintFromJson(c, where, &spec.id);
  if (!parsed) return snapshotError(parsed.status().message());
  spec.constraint = *parsed;
  if (!spec.constraint.mesh.isVertex()) {
    const json& b = c["mesh"]["bary"];
    spec.constraint.mesh.bary = Eigen::Vector3d(b[0].get<double>(), b[1].get<double>(), b[2].get<double>());
  }
  return spec;
}

}  // namespace

json toSnapshotJson(const EditHistory& history) {
  const EditHistory::Snapshot h = history.snapshot();
  json constraints = json::array(), stickers = json::array(), states = json::array(), requests = json::array();
  std::unordered_map<std::string, size_t> constraint_index, sticker_index;
  for (const auto& state : h.states) {
    json sticker_refs = json::array();
    for (const StickerSpec& s : state->stickers) {
      json refs = json::array();
      for (const ConstraintSpec& c : s.constraints)
        refs.push_back(intern(constraint_index, constraints, protocol::toJson(c.constraint, c.id)));
      sticker_refs.push_back(intern(sticker_index, stickers, stickerJson(s, std::move(refs))));
    }
    states.push_back({{"next_id", state->next_id}, {"stickers", std::move(sticker_refs)}});
  }
  for (const auto& [r, a] : h.requests) requests.push_back(json::array({r, a.revision, a.created}));
  return {{"v", kHistorySnapshotVersion},
          {"revision", h.revision},
          {"cursor", h.cursor},
          {"merge_key", h.merge_key},
          {"constraints", std::move(constraints)},
          {"stickers", std::move(stickers)},
          {"states", std::move(states)},
          {"requests", std::move(requests)}};
}

Expected<EditHistory> historyFromSnapshotJson(std::string_view text, size_t max_states) {
  JsonParseOptions po;
  po.max_depth = kSnapshotMaxDepth;
  auto parsed = parseJson(text, po);
  if (!parsed) return snapshotError(parsed.status().message());
  const json& doc = *parsed;
  if (!doc.is_object()) return snapshotError("expected a JSON object");
  auto v = doc.find("v");
  if (v == doc.end() || !v->is_number_integer())
    return snapshotError("no version (\"v\"): not a snapshot this build wrote");
  if (*v != kHistorySnapshotVersion)
    return snapshotError("version " + v->dump() + ", this build reads version " +
                         std::to_string(kHistorySnapshotVersion));

  std::vector<ConstraintSpec> constraints;
  FLEXI_ASSIGN_OR_RETURN(const json* cs, arrayField(doc, "constraints", ""));
  constraints.reserve(cs->size());
  for (size_t i = 0; i < cs->size(); ++i) {
    FLEXI_ASSIGN_OR_RETURN(ConstraintSpec c, snapshotConstraint((*cs)[i], "constraints[" + std::to_string(i) + "]"));
    constraints.push_back(std::move(c));
  }

  std::vector<StickerSpec> stickers;
  FLEXI_ASSIGN_OR_RETURN(const json* ss, arrayField(doc, "stickers", ""));
  stickers.reserve(ss->size());
  for (size_t i = 0; i < ss->size(); ++i) {
    const std::string where = "stickers[" + std::to_string(i) + "]";
    const json& x = (*ss)[i];
    if (!x.is_object() || !x.contains("id") || !x["id"].is_string() || !x.contains("image") || !x["image"].is_string())
      return snapshotError(where + ": a sticker needs a string id and image");
    StickerSpec sticker;
    sticker.id = x["id"].get<std::string>();
    sticker.image = x["image"].get<std::string>();
    auto options = protocol::stickerOptionsFromJson(x);  // its other fields are read here
    if (!options) return snapshotError(where + ": " + options.status().message());
    applyStickerOptions(*options, sticker);
    FLEXI_ASSIGN_OR_RETURN(const json* refs, arrayField(x, "constraints", where + "."));
    for (size_t k = 0; k < refs->size(); ++k) {
      FLEXI_ASSIGN_OR_RETURN(
          size_t c, tableIndex((*refs)[k], constraints.size(), where + ".constraints[" + std::to_string(k) + "]"));
      sticker.constraints.push_back(constraints[c]);
    }
    stickers.push_back(std::move(sticker));
  }

  FLEXI_ASSIGN_OR_RETURN(const json* st, arrayField(doc, "states", ""));
  if (st->empty()) return snapshotError("states: expected at least one state");
  EditHistory::Snapshot h;
  h.states.reserve(st->size());
  for (size_t i = 0; i < st->size(); ++i) {
    const std::string where = "states[" + std::to_string(i) + "]";
    const json& x = (*st)[i];
    if (!x.is_object()) return snapshotError(where + ": expected an object");
    auto next_id = x.find("next_id");
    if (next_id == x.end() || !next_id->is_number_integer())
      return snapshotError(where + ".next_id: expected an integer");
    SessionState state;
    state.next_id = next_id->get<int64_t>();
    FLEXI_ASSIGN_OR_RETURN(const json* refs, arrayField(x, "stickers", where + "."));
    for (size_t k = 0; k < refs->size(); ++k) {
      FLEXI_ASSIGN_OR_RETURN(size_t s,
                             tableIndex((*refs)[k], stickers.size(), where + ".stickers[" + std::to_string(k) + "]"));
      state.stickers.push_back(stickers[s]);
    }
    h.states.push_back(std::make_shared<const SessionState>(std::move(state)));
  }
  FLEXI_ASSIGN_OR_RETURN(const uint64_t cursor, unsignedField(doc, "cursor", ""));
  h.cursor = static_cast<size_t>(cursor);
  FLEXI_ASSIGN_OR_RETURN(h.revision, unsignedField(doc, "revision", ""));
  auto key = doc.find("merge_key");
  if (key == doc.end() || !key->is_string()) return snapshotError("merge_key: expected a string");
  h.merge_key = key->get<std::string>();

  FLEXI_ASSIGN_OR_RETURN(const json* rs, arrayField(doc, "requests", ""));
  for (size_t i = 0; i < rs->size(); ++i) {
    const json& r = (*rs)[i];
    if (!r.is_array() || r.size() != 3 || !r[0].is_string() || !r[1].is_number_unsigned() || !r[2].is_string())
      return snapshotError("requests[" + std::to_string(i) + "]: expected [request id, revision, created id]");
    const std::string request = r[0].get<std::string>();
    if (request.empty() || request.size() > kMaxRequestIdBytes)
      return snapshotError("requests[" + std::to_string(i) + "]: a request id is 1 to " +
                           std::to_string(kMaxRequestIdBytes) + " bytes");
    h.requests.emplace_back(request, EditAnswer{r[1].get<uint64_t>(), r[2].get<std::string>()});
  }
  auto restored = EditHistory::restore(std::move(h), max_states);
  if (!restored) return snapshotError(restored.status().message());
  return restored;
}

}  // namespace flexi::server
