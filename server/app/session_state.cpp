#include "server/app/session_state.h"

#include <algorithm>
#include <cmath>

#include "core/common/json_parse.h"
#include "protocol/constraints_json.h"

namespace flexi::server {
namespace {

using nlohmann::json;

Status fieldError(const std::string& field, const std::string& what) { return invalidArgument(field + ": " + what); }

// Only these fields may appear in each op (a typo must not be silently ignored).
Status checkFields(const json& edit, std::initializer_list<const char*> allowed) {
  for (auto it = edit.begin(); it != edit.end(); ++it) {
    bool ok = it.key() == "op" || it.key() == "request";  // any op may carry a request id
    for (const char* a : allowed) ok = ok || it.key() == a;
    if (!ok)
      return invalidArgument("unknown field \"" + it.key() + "\" for op \"" + edit["op"].get<std::string>() + "\"");
  }
  return Status::ok();
}

Expected<std::string> stringField(const json& edit, const char* name, bool required = true) {
  auto it = edit.find(name);
  if (it == edit.end()) {
    if (required) return fieldError(name, "required field missing");
    return std::string();
  }
  if (!it->is_string()) return fieldError(name, "expected a string");
  return it->get<std::string>();
}

Status stickerOptions(const json& edit, StickerSpec& s) {
  if (auto it = edit.find("name"); it != edit.end()) {
    if (!it->is_string()) return fieldError("name", "expected a string");
    s.name = it->get<std::string>();
    if (s.name.size() > 200) return fieldError("name", "longer than 200 bytes");
  }
  if (auto it = edit.find("mask"); it != edit.end()) {
    if (it->is_null()) {
      s.mask.clear();
    } else if (it->is_string()) {
      s.mask = it->get<std::string>();
    } else {
      return fieldError("mask", "expected an asset id or null");
    }
  }
  if (auto it = edit.find("mode"); it != edit.end()) {
    auto m = parseMappingMode(it->is_string() ? it->get<std::string>() : it->dump());
    if (!m) return fieldError("mode", m.status().message());
    s.mode = *m;
  }
  if (auto it = edit.find("dbuffer"); it != edit.end()) {
    if (!it->is_boolean()) return fieldError("dbuffer", "expected true or false");
    s.use_dbuffer = it->get<bool>();
  }
  if (auto it = edit.find("local_cull"); it != edit.end()) {
    if (!it->is_boolean()) return fieldError("local_cull", "expected true or false");
    s.local.enabled = it->get<bool>();
  }
  if (auto it = edit.find("cull_cos"); it != edit.end()) {
    if (!it->is_number()) return fieldError("cull_cos", "expected a number in [-1, 1)");
    s.local.min_cos = it->get<double>();
    if (Status st = validateLocalCull(s.local); !st) return fieldError("cull_cos", st.message());
  }
  return Status::ok();
}

Status checkPoint(const SurfacePoint& p, const MeshSize& mesh) {
  if (p.isVertex()) {
    if (p.vertex >= mesh.vertices)
      return fieldError("mesh.vertex", "vertex " + std::to_string(p.vertex) + " does not exist (the mesh has " +
                                           std::to_string(mesh.vertices) + ")");
  } else if (p.face >= mesh.faces) {
    return fieldError("mesh.face", "face " + std::to_string(p.face) + " does not exist (the mesh has " +
                                       std::to_string(mesh.faces) + ")");
  }
  return Status::ok();
}

// Reads "mesh" and/or "image" of a constraint edit into c (through the protocol's own parser, so
// that the WebSocket and the constraint files accept exactly the same points).
Status constraintFields(const json& edit, Constraint& c, bool require_both, const MeshSize& mesh) {
  json doc = json::object();
  const bool has_mesh = edit.contains("mesh"), has_image = edit.contains("image");
  if (require_both && (!has_mesh || !has_image)) return invalidArgument("a constraint needs \"mesh\" and \"image\"");
  if (!has_mesh && !has_image) return invalidArgument("move_constraint needs \"mesh\" or \"image\"");
  doc["mesh"] = has_mesh ? edit["mesh"] : protocol::toJson(c)["mesh"];
  doc["image"] = has_image ? edit["image"] : json::array({c.image.x(), c.image.y()});
  FLEXI_ASSIGN_OR_RETURN(Constraint parsed, protocol::constraintFromJson(doc, "constraint"));
  FLEXI_RETURN_IF_ERROR(checkPoint(parsed.mesh, mesh));
  c = parsed;
  return Status::ok();
}

StickerSpec* findSticker(SessionState& s, const std::string& id) {
  for (StickerSpec& x : s.stickers)
    if (x.id == id) return &x;
  return nullptr;
}

}  // namespace

Status checkRequestId(const json& edit) {
  if (!edit.is_object()) return Status::ok();
  auto it = edit.find("request");
  if (it == edit.end()) return Status::ok();
  if (!it->is_string() || it->get_ref<const std::string&>().empty() ||
      it->get_ref<const std::string&>().size() > kMaxRequestIdBytes)
    return fieldError("request", "a request id is 1 to " + std::to_string(kMaxRequestIdBytes) + " bytes");
  return Status::ok();
}

Expected<EditOutcome> applyEdit(const SessionState& state, const json& edit, const MeshSize& mesh,
                                const SessionLimits& limits) {
  if (!edit.is_object()) return invalidArgument("an edit must be a JSON object");
  auto op_it = edit.find("op");
  if (op_it == edit.end() || !op_it->is_string()) return invalidArgument("op: required string field missing");
  const std::string op = op_it->get<std::string>();
  // The request id is LiveSession's (repeats are answered, not applied); here only its form.
  FLEXI_RETURN_IF_ERROR(checkRequestId(edit));
  EditOutcome out{state, {}, {}};
  SessionState& s = out.state;

  if (op == "add_sticker") {
    FLEXI_RETURN_IF_ERROR(checkFields(edit, {"image", "name", "mask", "mode", "dbuffer", "local_cull", "cull_cos"}));
    // A malformed edit is refused as such (422) whatever the limits; only a valid one can be one
    // too many (413).
    StickerSpec sticker;
    FLEXI_ASSIGN_OR_RETURN(sticker.image, stringField(edit, "image"));
    if (sticker.image.empty()) return fieldError("image", "must name an uploaded image");
    FLEXI_RETURN_IF_ERROR(stickerOptions(edit, sticker));
    if (static_cast<int>(s.stickers.size()) >= limits.max_stickers)
      return resourceExhausted("a session holds at most " + std::to_string(limits.max_stickers) + " stickers");
    sticker.id = "s" + std::to_string(s.next_id++);
    if (sticker.name.empty()) sticker.name = "Sticker " + std::to_string(s.stickers.size() + 1);
    out.created = sticker.id;
    s.stickers.push_back(std::move(sticker));
    return out;
  }
  if (op == "update_sticker" || op == "remove_sticker" || op == "move_sticker" || op == "add_constraint" ||
      op == "move_constraint" || op == "delete_constraint") {
    FLEXI_ASSIGN_OR_RETURN(const std::string sid, stringField(edit, "sticker"));
    StickerSpec* sticker = findSticker(s, sid);
    if (!sticker) return fieldError("sticker", "no sticker \"" + sid + "\" in this session");
    if (op == "update_sticker") {
      FLEXI_RETURN_IF_ERROR(
          checkFields(edit, {"sticker", "name", "mask", "mode", "dbuffer", "local_cull", "cull_cos"}));
      FLEXI_RETURN_IF_ERROR(stickerOptions(edit, *sticker));
      return out;
    }
    if (op == "remove_sticker") {
      FLEXI_RETURN_IF_ERROR(checkFields(edit, {"sticker"}));
      std::erase_if(s.stickers, [&](const StickerSpec& x) { return x.id == sid; });
      return out;
    }
    if (op == "move_sticker") {
      FLEXI_RETURN_IF_ERROR(checkFields(edit, {"sticker", "index"}));
      auto it = edit.find("index");
      if (it == edit.end() || !it->is_number_integer()) return fieldError("index", "expected an integer");
      const int64_t index = it->get<int64_t>();
      if (index < 0 || index >= static_cast<int64_t>(s.stickers.size()))
        return fieldError("index", "must be in [0, " + std::to_string(s.stickers.size()) + ")");
      const auto from = std::find_if(s.stickers.begin(), s.stickers.end(), [&](auto& x) { return x.id == sid; });
      StickerSpec moved = std::move(*from);
      s.stickers.erase(from);
      s.stickers.insert(s.stickers.begin() + index, std::move(moved));
      return out;
    }
    if (op == "add_constraint") {
      FLEXI_RETURN_IF_ERROR(checkFields(edit, {"sticker", "mesh", "image"}));
      ConstraintSpec c;
      FLEXI_RETURN_IF_ERROR(constraintFields(edit, c.constraint, true, mesh));  // validity before the limit
      if (static_cast<int>(sticker->constraints.size()) >= limits.max_constraints_per_sticker)
        return resourceExhausted("a sticker holds at most " + std::to_string(limits.max_constraints_per_sticker) +
                                 " constraints");
      c.id = "c" + std::to_string(s.next_id++);
      out.created = c.id;
      sticker->constraints.push_back(std::move(c));
      return out;
    }
    FLEXI_ASSIGN_OR_RETURN(const std::string cid, stringField(edit, "constraint"));
    auto c = std::find_if(sticker->constraints.begin(), sticker->constraints.end(),
                          [&](const ConstraintSpec& x) { return x.id == cid; });
    if (c == sticker->constraints.end())
      return fieldError("constraint", "no constraint \"" + cid + "\" in sticker \"" + sid + "\"");
    if (op == "move_constraint") {
      FLEXI_RETURN_IF_ERROR(checkFields(edit, {"sticker", "constraint", "mesh", "image", "drag"}));
      FLEXI_RETURN_IF_ERROR(constraintFields(edit, c->constraint, false, mesh));
      FLEXI_ASSIGN_OR_RETURN(const std::string drag, stringField(edit, "drag", /*required=*/false));
      if (edit.contains("drag") && (drag.empty() || drag.size() > kMaxDragIdBytes))
        return fieldError("drag", "a drag id is 1 to " + std::to_string(kMaxDragIdBytes) + " bytes");
      // Sticker and constraint in the key: one gesture moves one constraint.
      if (!drag.empty()) out.merge_key = sid + "/" + cid + "/" + drag;
      return out;
    }
    FLEXI_RETURN_IF_ERROR(checkFields(edit, {"sticker", "constraint"}));
    sticker->constraints.erase(c);
    return out;
  }
  return invalidArgument("op: unknown op \"" + op + "\"");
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
    json options = x;
    options.erase("id");
    options.erase("image");
    options.erase("constraints");
    if (Status st = stickerOptions(options, sticker); !st) return parseError("session state: " + st.message());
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

EditHistory::EditHistory(SessionState initial, size_t max_states) : max_states_(std::max<size_t>(2, max_states)) {
  states_.push_back(std::make_shared<const SessionState>(std::move(initial)));
}

void EditHistory::push(SessionState state, const std::string& merge_key) {
  ++revision_;
  auto shared = std::make_shared<const SessionState>(std::move(state));
  // The next step of the same gesture, right after the previous one: it replaces that state, so
  // one undo takes the whole gesture back. Nothing was undone in between (that clears the key).
  if (!merge_key.empty() && merge_key == last_merge_key_ && cursor_ + 1 == states_.size() && cursor_ > 0) {
    states_[cursor_] = std::move(shared);
    return;
  }
  last_merge_key_ = merge_key;
  states_.resize(cursor_ + 1);  // what undo left to redo is gone
  states_.push_back(std::move(shared));
  if (states_.size() > max_states_) states_.erase(states_.begin());
  cursor_ = states_.size() - 1;
}

bool EditHistory::undo() {
  if (!canUndo()) return false;
  --cursor_;
  ++revision_;
  last_merge_key_.clear();
  return true;
}

bool EditHistory::redo() {
  if (!canRedo()) return false;
  ++cursor_;
  ++revision_;
  last_merge_key_.clear();
  return true;
}

Expected<PreparedEdit> EditHistory::prepare(const json& original, const MeshSize& mesh,
                                            const SessionLimits& limits) const {
  PreparedEdit p;
  FLEXI_RETURN_IF_ERROR(checkRequestId(original));
  json edit = original;
  if (edit.is_object()) {
    if (auto it = edit.find("request"); it != edit.end()) {
      p.request = it->get<std::string>();
      edit.erase(it);
    }
  }
  if (!p.request.empty()) {
    if (const EditAnswer* seen = answerFor(p.request)) {
      p.kind = PreparedEdit::Kind::kRepeat;
      p.first = *seen;
      return p;
    }
  }
  if (!edit.is_object() || !edit.contains("op") || !edit["op"].is_string())
    return invalidArgument("an edit is a JSON object with a string \"op\"");
  const std::string op = edit["op"].get<std::string>();
  if (op == "undo" || op == "redo") {
    if (edit.size() != 1) return invalidArgument(op + " takes no fields");
    if (op == "undo" ? !canUndo() : !canRedo()) return failedPrecondition("nothing to " + op);
    p.kind = op == "undo" ? PreparedEdit::Kind::kUndo : PreparedEdit::Kind::kRedo;
    // Journaled in one form whatever the client sent (the fields were checked above).
    json journaled = {{"op", op}};
    if (!p.request.empty()) journaled["request"] = p.request;
    p.journal_json = journaled.dump();
    return p;
  }
  FLEXI_ASSIGN_OR_RETURN(p.outcome, applyEdit(current(), edit, mesh, limits));
  // The journal keeps the edit as sent, request id included, so that it is remembered after a replay.
  p.journal_json = original.dump();
  p.drag = op == "move_constraint" && edit.contains("image") && !edit.contains("mesh");
  return p;
}

EditAnswer EditHistory::commit(PreparedEdit edit) {
  if (edit.kind == PreparedEdit::Kind::kRepeat) return edit.first;
  EditAnswer answer;
  if (edit.kind == PreparedEdit::Kind::kApply) {
    answer.created = edit.outcome.created;
    push(std::move(edit.outcome.state), edit.outcome.merge_key);
  } else {
    const bool moved = edit.kind == PreparedEdit::Kind::kUndo ? undo() : redo();
    FLEXI_ASSERT(moved, "a prepared undo or redo found nothing to move to (the history changed since prepare)");
  }
  answer.revision = revision_;
  rememberRequest(edit.request, answer);
  return answer;
}

const EditAnswer* EditHistory::answerFor(const std::string& request) const {
  auto it = requests_.find(request);
  return it == requests_.end() ? nullptr : &it->second;
}

void EditHistory::rememberRequest(const std::string& request, const EditAnswer& answer) {
  if (request.empty() || !requests_.emplace(request, answer).second) return;
  request_order_.push_back(request);
  if (request_order_.size() > kRememberedRequests) {
    requests_.erase(request_order_.front());
    request_order_.pop_front();
  }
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
  if (it == obj.end() || !it->is_number_unsigned()) return snapshotError(where + name + ": expected an unsigned integer");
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

json EditHistory::toSnapshotJson() const {
  json constraints = json::array(), stickers = json::array(), states = json::array(), requests = json::array();
  std::unordered_map<std::string, size_t> constraint_index, sticker_index;
  for (const auto& state : states_) {
    json sticker_refs = json::array();
    for (const StickerSpec& s : state->stickers) {
      json refs = json::array();
      for (const ConstraintSpec& c : s.constraints)
        refs.push_back(intern(constraint_index, constraints, protocol::toJson(c.constraint, c.id)));
      sticker_refs.push_back(intern(sticker_index, stickers, stickerJson(s, std::move(refs))));
    }
    states.push_back({{"next_id", state->next_id}, {"stickers", std::move(sticker_refs)}});
  }
  for (const std::string& r : request_order_) {
    const EditAnswer& a = requests_.at(r);
    requests.push_back(json::array({r, a.revision, a.created}));
  }
  return {{"v", kHistorySnapshotVersion},
          {"revision", revision_},
          {"cursor", cursor_},
          {"merge_key", last_merge_key_},
          {"constraints", std::move(constraints)},
          {"stickers", std::move(stickers)},
          {"states", std::move(states)},
          {"requests", std::move(requests)}};
}

Expected<EditHistory> EditHistory::fromSnapshotJson(std::string_view text, size_t max_states) {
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
    json options = x;
    options.erase("id");
    options.erase("image");
    options.erase("constraints");
    if (Status st = stickerOptions(options, sticker); !st) return snapshotError(where + ": " + st.message());
    FLEXI_ASSIGN_OR_RETURN(const json* refs, arrayField(x, "constraints", where + "."));
    for (size_t k = 0; k < refs->size(); ++k) {
      FLEXI_ASSIGN_OR_RETURN(size_t c, tableIndex((*refs)[k], constraints.size(),
                                                  where + ".constraints[" + std::to_string(k) + "]"));
      sticker.constraints.push_back(constraints[c]);
    }
    stickers.push_back(std::move(sticker));
  }

  FLEXI_ASSIGN_OR_RETURN(const json* st, arrayField(doc, "states", ""));
  if (st->empty()) return snapshotError("states: expected at least one state");
  EditHistory h({}, max_states);
  h.states_.clear();
  h.states_.reserve(st->size());
  for (size_t i = 0; i < st->size(); ++i) {
    const std::string where = "states[" + std::to_string(i) + "]";
    const json& x = (*st)[i];
    if (!x.is_object()) return snapshotError(where + ": expected an object");
    auto next_id = x.find("next_id");
    if (next_id == x.end() || !next_id->is_number_integer()) return snapshotError(where + ".next_id: expected an integer");
    SessionState state;
    state.next_id = next_id->get<int64_t>();
    FLEXI_ASSIGN_OR_RETURN(const json* refs, arrayField(x, "stickers", where + "."));
    for (size_t k = 0; k < refs->size(); ++k) {
      FLEXI_ASSIGN_OR_RETURN(size_t s, tableIndex((*refs)[k], stickers.size(),
                                                  where + ".stickers[" + std::to_string(k) + "]"));
      state.stickers.push_back(stickers[s]);
    }
    h.states_.push_back(std::make_shared<const SessionState>(std::move(state)));
  }
  FLEXI_ASSIGN_OR_RETURN(const uint64_t cursor, unsignedField(doc, "cursor", ""));
  if (cursor >= h.states_.size())
    return snapshotError("cursor " + std::to_string(cursor) + " is past the " + std::to_string(h.states_.size()) +
                         " states");
  h.cursor_ = static_cast<size_t>(cursor);
  FLEXI_ASSIGN_OR_RETURN(h.revision_, unsignedField(doc, "revision", ""));
  auto key = doc.find("merge_key");
  if (key == doc.end() || !key->is_string()) return snapshotError("merge_key: expected a string");
  h.last_merge_key_ = key->get<std::string>();
  // A smaller max_states than the writer's: the oldest states go, as pushes would have dropped them.
  while (h.states_.size() > h.max_states_ && h.cursor_ > 0) {
    h.states_.erase(h.states_.begin());
    --h.cursor_;
  }

  FLEXI_ASSIGN_OR_RETURN(const json* rs, arrayField(doc, "requests", ""));
  for (size_t i = 0; i < rs->size(); ++i) {
    const json& r = (*rs)[i];
    if (!r.is_array() || r.size() != 3 || !r[0].is_string() || !r[1].is_number_unsigned() || !r[2].is_string())
      return snapshotError("requests[" + std::to_string(i) + "]: expected [request id, revision, created id]");
    const std::string request = r[0].get<std::string>();
    if (request.empty() || request.size() > kMaxRequestIdBytes)
      return snapshotError("requests[" + std::to_string(i) + "]: a request id is 1 to " +
                           std::to_string(kMaxRequestIdBytes) + " bytes");
    h.rememberRequest(request, EditAnswer{r[1].get<uint64_t>(), r[2].get<std::string>()});
  }
  return h;
}

}  // namespace flexi::server
