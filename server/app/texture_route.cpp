#include "server/app/texture_route.h"

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "core/io/mesh_reader.h"
#include "core/texturing/texturing_engine.h"
#include "protocol/constraints_json.h"
#include "server/app/http_util.h"
#include "server/app/multipart.h"

namespace flexi::server {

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
  std::vector<StickerSpec> stickers;
  for (size_t k = 0; k < images.size(); ++k) {
    const std::string n = std::to_string(k + 1), where = "constraints " + n + ": ";
    auto set = protocol::parseConstraintSet(constraint_parts[k]->body);
    if (!set) return problemResponse(req, Status(set.status().code(), where + set.status().message()));
    if (Status st = protocol::validateAgainstMesh(*set, mesh->numVertices(), mesh->numFaces()); !st)
      return problemResponse(req, Status(st.code(), where + st.message()));
    if (static_cast<int>(set->constraints.size()) > mo.limits.max_constraints_per_sticker)
      return problemResponse(req, http::status::payload_too_large,
                             where + "a sticker holds at most " + std::to_string(mo.limits.max_constraints_per_sticker) +
                                 " constraints");
    StickerSpec sticker{.id = "s" + n, .image = "image" + n};
    sticker.mode = mode_override.value_or(set->mode.value_or(kDefaultMappingMode));
    for (size_t i = 0; i < set->constraints.size(); ++i)
      sticker.constraints.push_back({"c" + std::to_string(i + 1), set->constraints[i]});
    stickers.push_back(std::move(sticker));
    assets["image" + n] = std::string(images[k]->body);
  }
  auto loader = [&assets](const std::string& id) -> Expected<std::string> {
    auto it = assets.find(id);
    if (it == assets.end()) return notFound("no image " + id);
    return it->second;
  };
  auto model = paintModel(std::move(mesh).value(), stickers, loader, to);
  if (!model) return problemResponse(req, model.status());
  for (size_t k = 0; k < model->frame.stickers.size(); ++k)
    if (!model->frame.stickers[k].painted)
      return problemResponse(req, http::status::unprocessable_entity,
                             "image " + std::to_string(k + 1) + ": " + model->frame.stickers[k].problem);
  auto glb = texturedGlb(model->mesh, model->atlas, model->frame.atlas, {.draco = draco == "1" || draco == "true"});
  if (!glb) return problemResponse(req, glb.status());
  Response r = binaryResponse(req, std::string(glb->begin(), glb->end()), "model/gltf-binary");
  r.set("X-Painted-Texels", std::to_string(model->frame.painted_texels));
  return r;
}

}  // namespace flexi::server
