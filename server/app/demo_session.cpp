#include "server/app/demo_session.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/io/obj_writer.h"
#include "core/synthetic/mug_scene.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/procedural_texture.h"

namespace flexi::server {

Expected<std::string> createDemoSession(SessionManager& sessions) {
  const MugSceneOptions options;
  const PhotoScene scene = makeMugScene(options);
  // The model as an OBJ upload, exactly what a user would send (writeObj keeps its UVs).
  const std::filesystem::path tmp =
      std::filesystem::temp_directory_path() / ("flexistickers_demo_" + std::to_string(::getpid()) + ".obj");
  FLEXI_RETURN_IF_ERROR(writeObj(scene.model, tmp.string()));
  std::string obj;
  {
    std::ifstream in(tmp, std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    obj = text.str();
  }
  std::filesystem::remove(tmp);
  FLEXI_ASSIGN_OR_RETURN(std::shared_ptr<LiveSession> session, sessions.create(obj, "obj"));
  // The photo: the object carrying the mug's print through the model's UVs (the server reuses them
  // as its atlas: they are all in [0, 1]), lit from the upper left in front of a plain backdrop.
  const MipPyramid texture = MipPyramid::build(makeMugTexture(mugTextureOptions(options)));
  const PhotoRenderOptions po = mugPhotoRenderOptions(scene);
  FLEXI_ASSIGN_OR_RETURN(SyntheticPhoto photo, SyntheticPhoto::render(scene.object, scene.model.uvs,
                                                                      scene.model.face_uvs, texture, scene.camera, po));
  FLEXI_ASSIGN_OR_RETURN(std::vector<uint8_t> png, encodeImage(toImage8(photo.image())));
  FLEXI_ASSIGN_OR_RETURN(
      SessionManager::StoredImage image,
      sessions.putImage(std::string_view(reinterpret_cast<const char*>(png.data()), png.size()), "mug photo"));
  FLEXI_ASSIGN_OR_RETURN(LiveSession::EditAck sticker,
                         session->edit({{"op", "add_sticker"}, {"image", image.id}, {"name", "Mug photo"}}));
  for (const Constraint& c : scene.constraints)
    FLEXI_RETURN_IF_ERROR(session
                              ->edit({{"op", "add_constraint"},
                                      {"sticker", sticker.created},
                                      {"mesh", {{"vertex", c.mesh.vertex}}},
                                      {"image", {c.image.x(), c.image.y()}}})
                              .status());
  return session->id();
}

}  // namespace flexi::server
