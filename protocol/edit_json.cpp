#include "protocol/edit_json.h"

#include <cmath>

#include "core/visibility/local_culling.h"
#include "protocol/constraints_json.h"

namespace flexi::protocol {

using nlohmann::json;

namespace {

Status fieldError(const std::string& field, const std::string& what) { return invalidArgument(field + ": " + what); }

// Only these fields may appear in each op (a typo must not be silently ignored).
Status checkFields(const json& edit, const std::string& op, std::initializer_list<const char*> allowed) {
  for (auto it = edit.begin(); it != edit.end(); ++it) {
    bool ok = it.key() == "op" || it.key() == "request";  // any op may carry a request id
    for (const char* a : allowed) ok = ok || it.key() == a;
    if (!ok) return invalidArgument("unknown field \"" + it.key() + "\" for op \"" + op + "\"");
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

Status checkRequestId(const json& edit, std::string* request) {
  auto it = edit.find("request");
  if (it == edit.end()) return Status::ok();
  if (!it->is_string() || it->get_ref<const std::string&>().empty() ||
      it->get_ref<const std::string&>().size() > kMaxRequestIdBytes)
    return fieldError("request", "a request id is 1 to " + std::to_string(kMaxRequestIdBytes) + " bytes");
  *request = it->get<std::string>();
  return Status::ok();
}

// "mesh" and "image" of a constraint edit, through the protocol's own constraint parser (so that
// the WebSocket and the constraint files accept exactly the same points). A part the edit does
// not give is a valid placeholder here, so that errors are only ever about what was sent. The
// barycentric coordinates are kept as sent: the parser's renormalized ones are what applying the
// edit makes of them (normalizedBary).
Status constraintFields(const json& edit, std::optional<SurfacePoint>* mesh, std::optional<Eigen::Vector2d>* image) {
  json doc = json::object();
  const bool has_mesh = edit.contains("mesh"), has_image = edit.contains("image");
  doc["mesh"] = has_mesh ? edit["mesh"] : json{{"vertex", 0}};
  doc["image"] = has_image ? edit["image"] : json::array({0, 0});
  FLEXI_ASSIGN_OR_RETURN(Constraint parsed, constraintFromJson(doc, "constraint"));
  if (has_mesh) {
    if (!parsed.mesh.isVertex()) {
      const json& b = doc["mesh"]["bary"];
      parsed.mesh.bary = Eigen::Vector3d(b[0].get<double>(), b[1].get<double>(), b[2].get<double>());
    }
    *mesh = parsed.mesh;
  }
  if (has_image) *image = parsed.image;
  return Status::ok();
}

// A double as the journal writes it (toJson's contract): integral values as integers.
json number(double x) {
  constexpr double kExact = 9007199254740992.0;  // 2^53: every integer below is a double
  if (std::isfinite(x) && x == std::floor(x) && std::abs(x) < kExact) return static_cast<int64_t>(x);
  return x;
}

json pointJson(const SurfacePoint& p) {
  if (p.isVertex()) return {{"vertex", p.vertex}};
  return {{"face", p.face}, {"bary", {number(p.bary[0]), number(p.bary[1]), number(p.bary[2])}}};
}

json imageJson(const Eigen::Vector2d& image) { return json::array({number(image.x()), number(image.y())}); }

void writeOptions(const StickerOptions& o, json& out) {
  if (o.name) out["name"] = *o.name;
  if (o.mask) out["mask"] = *o.mask ? json(**o.mask) : json(nullptr);
  if (o.mode) out["mode"] = toString(*o.mode);
  if (o.dbuffer) out["dbuffer"] = *o.dbuffer;
  if (o.local_cull) out["local_cull"] = *o.local_cull;
  if (o.cull_cos) out["cull_cos"] = number(*o.cull_cos);
}

}  // namespace

Expected<StickerOptions> stickerOptionsFromJson(const json& edit) {
  StickerOptions o;
  if (auto it = edit.find("name"); it != edit.end()) {
    if (!it->is_string()) return fieldError("name", "expected a string");
    o.name = it->get<std::string>();
    if (o.name->size() > kMaxStickerNameBytes)
      return fieldError("name", "longer than " + std::to_string(kMaxStickerNameBytes) + " bytes");
  }
  if (auto it = edit.find("mask"); it != edit.end()) {
    if (it->is_null()) {
      o.mask.emplace();
    } else if (it->is_string()) {
      o.mask = it->get<std::string>();
    } else {
      return fieldError("mask", "expected an asset id or null");
    }
  }
  if (auto it = edit.find("mode"); it != edit.end()) {
    auto m = parseMappingMode(it->is_string() ? it->get<std::string>() : it->dump());
    if (!m) return fieldError("mode", m.status().message());
    o.mode = *m;
  }
  if (auto it = edit.find("dbuffer"); it != edit.end()) {
    if (!it->is_boolean()) return fieldError("dbuffer", "expected true or false");
    o.dbuffer = it->get<bool>();
  }
  if (auto it = edit.find("local_cull"); it != edit.end()) {
    if (!it->is_boolean()) return fieldError("local_cull", "expected true or false");
    o.local_cull = it->get<bool>();
  }
  if (auto it = edit.find("cull_cos"); it != edit.end()) {
    if (!it->is_number()) return fieldError("cull_cos", "expected a number in [-1, 1)");
    LocalCullOptions local;
    local.min_cos = it->get<double>();
    if (Status st = validateLocalCull(local); !st) return fieldError("cull_cos", st.message());
    o.cull_cos = local.min_cos;
  }
  return o;
}

Expected<Edit> editFromJson(const json& edit) {
  Edit out;
  if (edit.is_object()) FLEXI_RETURN_IF_ERROR(checkRequestId(edit, &out.request));
  if (!edit.is_object() || !edit.contains("op") || !edit["op"].is_string())
    return invalidArgument("an edit is a JSON object with a string \"op\"");
  const std::string op = edit["op"].get<std::string>();

  if (op == "undo" || op == "redo") {
    if (edit.size() != (out.request.empty() ? 1u : 2u)) return invalidArgument(op + " takes no fields");
    if (op == "undo")
      out.op = Undo{};
    else
      out.op = Redo{};
    return out;
  }
  if (op == "add_sticker") {
    FLEXI_RETURN_IF_ERROR(
        checkFields(edit, op, {"image", "name", "mask", "mode", "dbuffer", "local_cull", "cull_cos"}));
    AddSticker a;
    FLEXI_ASSIGN_OR_RETURN(a.image, stringField(edit, "image"));
    if (a.image.empty()) return fieldError("image", "must name an uploaded image");
    FLEXI_ASSIGN_OR_RETURN(a.options, stickerOptionsFromJson(edit));
    out.op = std::move(a);
    return out;
  }
  if (op != "update_sticker" && op != "remove_sticker" && op != "move_sticker" && op != "add_constraint" &&
      op != "move_constraint" && op != "delete_constraint")
    return invalidArgument("op: unknown op \"" + op + "\"");

  FLEXI_ASSIGN_OR_RETURN(const std::string sticker, stringField(edit, "sticker"));
  if (op == "update_sticker") {
    FLEXI_RETURN_IF_ERROR(
        checkFields(edit, op, {"sticker", "name", "mask", "mode", "dbuffer", "local_cull", "cull_cos"}));
    UpdateSticker u{sticker, {}};
    FLEXI_ASSIGN_OR_RETURN(u.options, stickerOptionsFromJson(edit));
    out.op = std::move(u);
    return out;
  }
  if (op == "remove_sticker") {
    FLEXI_RETURN_IF_ERROR(checkFields(edit, op, {"sticker"}));
    out.op = RemoveSticker{sticker};
    return out;
  }
  if (op == "move_sticker") {
    FLEXI_RETURN_IF_ERROR(checkFields(edit, op, {"sticker", "index"}));
    auto it = edit.find("index");
    if (it == edit.end() || !it->is_number_integer()) return fieldError("index", "expected an integer");
    out.op = MoveSticker{sticker, it->get<int64_t>()};
    return out;
  }
  if (op == "add_constraint") {
    FLEXI_RETURN_IF_ERROR(checkFields(edit, op, {"sticker", "mesh", "image"}));
    if (!edit.contains("mesh") || !edit.contains("image"))
      return invalidArgument("a constraint needs \"mesh\" and \"image\"");
    std::optional<SurfacePoint> mesh;
    std::optional<Eigen::Vector2d> image;
    FLEXI_RETURN_IF_ERROR(constraintFields(edit, &mesh, &image));
    out.op = AddConstraint{sticker, *mesh, *image};
    return out;
  }
  FLEXI_ASSIGN_OR_RETURN(const std::string constraint, stringField(edit, "constraint"));
  if (op == "move_constraint") {
    FLEXI_RETURN_IF_ERROR(checkFields(edit, op, {"sticker", "constraint", "mesh", "image", "drag"}));
    MoveConstraint m{sticker, constraint, {}, {}, {}};
    if (!edit.contains("mesh") && !edit.contains("image"))
      return invalidArgument("move_constraint needs \"mesh\" or \"image\"");
    FLEXI_RETURN_IF_ERROR(constraintFields(edit, &m.mesh, &m.image));
    FLEXI_ASSIGN_OR_RETURN(m.drag, stringField(edit, "drag", /*required=*/false));
    if (edit.contains("drag") && (m.drag.empty() || m.drag.size() > kMaxDragIdBytes))
      return fieldError("drag", "a drag id is 1 to " + std::to_string(kMaxDragIdBytes) + " bytes");
    out.op = std::move(m);
    return out;
  }
  FLEXI_RETURN_IF_ERROR(checkFields(edit, op, {"sticker", "constraint"}));
  out.op = DeleteConstraint{sticker, constraint};
  return out;
}

const char* opName(const EditOp& op) {
  struct Name {
    const char* operator()(const AddSticker&) const { return "add_sticker"; }
    const char* operator()(const UpdateSticker&) const { return "update_sticker"; }
    const char* operator()(const RemoveSticker&) const { return "remove_sticker"; }
    const char* operator()(const MoveSticker&) const { return "move_sticker"; }
    const char* operator()(const AddConstraint&) const { return "add_constraint"; }
    const char* operator()(const MoveConstraint&) const { return "move_constraint"; }
    const char* operator()(const DeleteConstraint&) const { return "delete_constraint"; }
    const char* operator()(const Undo&) const { return "undo"; }
    const char* operator()(const Redo&) const { return "redo"; }
  };
  return std::visit(Name{}, op);
}

json toJson(const Edit& edit) {
  json out = {{"op", opName(edit.op)}};
  if (!edit.request.empty()) out["request"] = edit.request;
  std::visit(
      [&out](const auto& e) {
        using T = std::decay_t<decltype(e)>;
        if constexpr (std::is_same_v<T, AddSticker>) {
          out["image"] = e.image;
          writeOptions(e.options, out);
        } else if constexpr (std::is_same_v<T, UpdateSticker>) {
          out["sticker"] = e.sticker;
          writeOptions(e.options, out);
        } else if constexpr (std::is_same_v<T, RemoveSticker>) {
          out["sticker"] = e.sticker;
        } else if constexpr (std::is_same_v<T, MoveSticker>) {
          out["sticker"] = e.sticker;
          out["index"] = e.index;
        } else if constexpr (std::is_same_v<T, AddConstraint>) {
          out["sticker"] = e.sticker;
          out["mesh"] = pointJson(e.mesh);
          out["image"] = imageJson(e.image);
        } else if constexpr (std::is_same_v<T, MoveConstraint>) {
          out["sticker"] = e.sticker;
          out["constraint"] = e.constraint;
          if (e.mesh) out["mesh"] = pointJson(*e.mesh);
          if (e.image) out["image"] = imageJson(*e.image);
          if (!e.drag.empty()) out["drag"] = e.drag;
        } else if constexpr (std::is_same_v<T, DeleteConstraint>) {
          out["sticker"] = e.sticker;
          out["constraint"] = e.constraint;
        }
      },
      edit.op);
  return out;
}

}  // namespace flexi::protocol
