#include "server/app/session_state.h"

#include <algorithm>
#include <cmath>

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
  EditOutcome out{state, {}};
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

json toJson(const SessionState& state) {
  json stickers = json::array();
  for (const StickerSpec& s : state.stickers) {
    json cs = json::array();
    for (const ConstraintSpec& c : s.constraints) cs.push_back(protocol::toJson(c.constraint, c.id));
    stickers.push_back({{"id", s.id},
                        {"name", s.name},
                        {"image", s.image},
                        {"mask", s.mask.empty() ? json(nullptr) : json(s.mask)},
                        {"mode", toString(s.mode)},
                        {"dbuffer", s.use_dbuffer},
                        {"local_cull", s.local.enabled},
                        {"cull_cos", s.local.min_cos},
                        {"constraints", std::move(cs)}});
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
  states_.push_back(std::move(initial));
}

void EditHistory::push(SessionState state, const std::string& merge_key) {
  ++revision_;
  // The next step of the same gesture, right after the previous one: it replaces that state, so
  // one undo takes the whole gesture back. Nothing was undone in between (that clears the key).
  if (!merge_key.empty() && merge_key == last_merge_key_ && cursor_ + 1 == states_.size() && cursor_ > 0) {
    states_[cursor_] = std::move(state);
    return;
  }
  last_merge_key_ = merge_key;
  states_.resize(cursor_ + 1);  // what undo left to redo is gone
  states_.push_back(std::move(state));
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

}  // namespace flexi::server
