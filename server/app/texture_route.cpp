#include "server/app/texture_route.h"

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/io/mesh_reader.h"
#include "protocol/constraints_json.h"
#include "server/app/http_util.h"
#include "server/app/multipart.h"

namespace flexi::server {

using nlohmann::json;

Response textureOneShot(const Request& req, const SessionManager& sessions) {
  auto boundary = multipartBoundary(sv(req[http::field::content_type]));
  if (!boundary)
    return problemResponse(req,
                           boundary.status().code() == StatusCode::kParseError ? http::status::bad_request
                                                                                : http::status::unsupported_media_type,
                           boundary.status().message());
  auto parts = parseMultipart(req.body(), *boundary);
  if (!parts) return problemResponse(req, parts.status());
  const FormPart* mesh_part = nullptr;
  std::vector<const FormPart*> images, constraint_parts;
  std::string atlas_size, mode, draco;
  for (const FormPart& part : *parts) {
    if (part.name == "mesh") {
      if (mesh_part) return problemResponse(req, http::status::bad_request, "more than one \"mesh\" part");
      mesh_part = &part;
    } else if (part.name == "image") {
      images.push_back(&part);
    } else if (part.name == "constraints") {
      constraint_parts.push_back(&part);
    } else if (part.name == "atlas_size") {
      atlas_size = std::string(part.body);
    } else if (part.name == "mode") {
      mode = std::string(part.body);
    } else if (part.name == "draco") {
      draco = std::string(part.body);
    } else {
      return problemResponse(req, http::status::bad_request, "unknown form field \"" + part.name + "\"");
    }
  }
  if (!mesh_part) return problemResponse(req, http::status::bad_request, "the form has no \"mesh\" file");
  if (images.empty()) return problemResponse(req, http::status::bad_request, "the form has no \"image\" file");
  if (images.size() != constraint_parts.size())
    return problemResponse(req, http::status::bad_request,
                           std::to_string(images.size()) + " images but " + std::to_string(constraint_parts.size()) +
                               " constraint sets: each image needs its \"constraints\"");
  const ManagerOptions& mo = sessions.options();
  if (static_cast<int>(images.size()) > mo.limits.max_stickers)
    return problemResponse(req, http::status::payload_too_large,
                           "at most " + std::to_string(mo.limits.max_stickers) + " images per request");
  TexturingOptions to = mo.texturing;
  if (!atlas_size.empty()) {
    if (atlas_size.find_first_not_of("0123456789") != std::string::npos || atlas_size.size() > 5)
      return problemResponse(req, http::status::bad_request, "atlas_size: expected an integer");
    to.atlas_size = std::stoi(atlas_size);
  }
  std::optional<MappingMode> mode_override;
  if (!mode.empty()) {
    auto m = parseMappingMode(mode);
    if (!m) return problemResponse(req, http::status::bad_request, "mode: " + m.status().message());
    mode_override = *m;
  }
  auto mesh = readMeshFromMemory(mesh_part->body, mesh_part->filename, sessions.meshReadOptions());
  if (!mesh) return problemResponse(req, mesh.status());
  if (mesh->numFaces() > mo.max_mesh_faces)
    return problemResponse(
        req, http::status::payload_too_large,
        "the mesh has " + std::to_string(mesh->numFaces()) + " faces; at most " + std::to_string(mo.max_mesh_faces));
  std::map<std::string, std::string> assets;
  for (size_t k = 0; k < images.size(); ++k) assets["image" + std::to_string(k)] = std::string(images[k]->body);
  const MeshSize size{mesh->numVertices(), mesh->numFaces()};
  SessionState state;
  for (size_t k = 0; k < images.size(); ++k) {
    const std::string where = "constraints " + std::to_string(k + 1) + ": ";
    auto set = protocol::parseConstraintSet(constraint_parts[k]->body);
    if (!set) return problemResponse(req, Status(set.status().code(), where + set.status().message()));
    const MappingMode m = mode_override.value_or(set->mode.value_or(kDefaultMappingMode));
    auto added = applyEdit(
        state, {{"op", "add_sticker"}, {"image", "image" + std::to_string(k)}, {"mode", toString(m)}}, size, mo.limits);
    if (!added) return problemResponse(req, added.status());
    state = std::move(added->state);
    for (const Constraint& c : set->constraints) {
      json edit = protocol::toJson(c);
      edit["op"] = "add_constraint";
      edit["sticker"] = added->created;
      auto r = applyEdit(state, edit, size, mo.limits);
      if (!r) return problemResponse(req, Status(r.status().code(), where + r.status().message()));
      state = std::move(r->state);
    }
  }
  auto loader = [&assets](const std::string& id) -> Expected<std::string> {
    auto it = assets.find(id);
    if (it == assets.end()) return notFound("no image " + id);
    return it->second;
  };
  auto session = TexturingSession::create(std::move(mesh).value(), to, loader);
  if (!session) return problemResponse(req, session.status());
  auto frame = (*session)->render(state);
  if (!frame) return problemResponse(req, frame.status());
  for (size_t k = 0; k < frame->stickers.size(); ++k)
    if (!frame->stickers[k].painted)
      return problemResponse(req, http::status::unprocessable_entity,
                             "image " + std::to_string(k + 1) + ": " + frame->stickers[k].problem);
  auto glb = (*session)->exportGlb(state, draco == "1" || draco == "true");
  if (!glb) return problemResponse(req, glb.status());
  Response r = binaryResponse(req, std::string(glb->begin(), glb->end()), "model/gltf-binary");
  r.set("X-Painted-Texels", std::to_string(frame->painted_texels));
  return r;
}

}  // namespace flexi::server
