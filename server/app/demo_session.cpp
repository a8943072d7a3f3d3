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

Image8 demoSilhouetteMask(const SyntheticPhoto& photo, int erode) {
  const int w = photo.width(), h = photo.height();
  const std::vector<float> coverage = photo.coverage();
  // Fully covered pixels only (the anti-aliased rim mixes in the backdrop), then a square erosion.
  std::vector<uint8_t> inside(coverage.size());
  for (size_t k = 0; k < coverage.size(); ++k) inside[k] = coverage[k] >= 1.0f;
  std::vector<uint8_t> eroded = inside;
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      uint8_t keep = inside[static_cast<size_t>(j) * w + i];
      for (int b = -erode; b <= erode && keep; ++b)
        for (int a = -erode; a <= erode && keep; ++a) {
          const int x = i + a, y = j + b;
          keep = x >= 0 && x < w && y >= 0 && y < h && inside[static_cast<size_t>(y) * w + x];
        }
      eroded[static_cast<size_t>(j) * w + i] = keep;
    }
  Image8 mask;
  mask.width = w;
  mask.height = h;
  mask.rgba.resize(static_cast<size_t>(w) * h * 4);
  for (size_t k = 0; k < eroded.size(); ++k) {
    const uint8_t v = eroded[k] ? 255 : 0;
    mask.rgba[4 * k] = mask.rgba[4 * k + 1] = mask.rgba[4 * k + 2] = v;
    mask.rgba[4 * k + 3] = 255;
  }
  return mask;
}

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
  // Its silhouette mask, so that model points the mapping puts just outside the photographed mug
  // (its edges: the photographed mug is flared, the model straight) are not painted with the
  // backdrop. The photo itself stays opaque, background included, as a user would take it.
  FLEXI_ASSIGN_OR_RETURN(std::vector<uint8_t> mask_png, encodeImage(demoSilhouetteMask(photo)));
  FLEXI_ASSIGN_OR_RETURN(
      SessionManager::StoredImage mask,
      sessions.putImage(std::string_view(reinterpret_cast<const char*>(mask_png.data()), mask_png.size()),
                        "mug photo mask"));
  FLEXI_ASSIGN_OR_RETURN(
      LiveSession::EditAck sticker,
      session->edit({{"op", "add_sticker"}, {"image", image.id}, {"mask", mask.id}, {"name", "Mug photo"}}));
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
