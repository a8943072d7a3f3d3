#include "core/paint/atlas_painter.h"

#include <cmath>
#include <string>

#include "core/mesh/smooth_normals.h"
#include "core/paint/gutter_dilation.h"

namespace flexi {

Expected<AtlasPainter> AtlasPainter::create(const Mesh& mesh, const AtlasLayout& atlas, std::optional<LinearImage> base,
                                            const PaintOptions& options,
                                           std::shared_ptr<const MeshTopology> topology) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  if (!atlas.uvs || !atlas.face_uvs || atlas.face_uvs->rows() != mesh.faces.rows())
    return invalidArgument("atlas layout must have one UV triple per mesh face");
  if (atlas.width <= 0 || atlas.height <= 0 || atlas.width > 16384 || atlas.height > 16384)
    return invalidArgument("atlas size must be 1..16384 per side, got " + std::to_string(atlas.width) + "x" +
                           std::to_string(atlas.height));
  for (Eigen::Index f = 0; f < atlas.face_uvs->rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t u = (*atlas.face_uvs)(f, k);
      if (u < 0 || u >= atlas.uvs->rows())
        return invalidArgument("atlas face " + std::to_string(f) + " references UV " + std::to_string(u) +
                               " which does not exist");
    }
  if (!atlas.uvs->allFinite()) return invalidArgument("atlas UVs must be finite");
  if (base && (base->width != atlas.width || base->height != atlas.height))
    return invalidArgument("base texture is " + std::to_string(base->width) + "x" + std::to_string(base->height) +
                           ", the atlas " + std::to_string(atlas.width) + "x" + std::to_string(atlas.height));
  AtlasPainter p;
  p.options_ = options;
  p.width_ = atlas.width;
  p.height_ = atlas.height;
  p.faces_ = mesh.faces;
  p.uvs_ = *atlas.uvs;
  p.face_uvs_ = *atlas.face_uvs;
  p.num_vertices_ = mesh.numVertices();
  p.base_ = std::move(base);
  p.coverage_ = atlasCoverage(p.layout());
  p.dilation_ = dilationMap(p.coverage_, p.width_, p.height_);
  if (!topology) topology = computeTopology(mesh);
  if (topology->welded.to_welded.size() != static_cast<size_t>(mesh.numVertices()))
    return invalidArgument("the topology is not this mesh's");
  const Normals normals = smoothVertexNormals(mesh, topology->welded);
  p.feather_ = std::make_unique<FeatherSolver>(mesh, std::move(topology));
  p.vertex_normals_.resize(3 * static_cast<size_t>(normals.rows()));
  for (Eigen::Index v = 0; v < normals.rows(); ++v)
    for (int k = 0; k < 3; ++k) p.vertex_normals_[3 * v + k] = static_cast<float>(normals(v, k));
  return p;
}

Expected<render::PaintResult> AtlasPainter::paint(render::Renderer& renderer,
                                                  std::span<const StickerLayerInput> stickers) {
  const size_t S = stickers.size();
  layers_.resize(S);
  kept_faces_.resize(S);
  vertex_toward_.resize(S);
  for (size_t s = 0; s < S; ++s) {
    const StickerLayerInput& in = stickers[s];
    const std::string where = "sticker " + std::to_string(s) + ": ";
    if (!in.image || in.image->empty()) return invalidArgument(where + "no image");
    if (!in.mapping) return invalidArgument(where + "no mapping");
    if (in.mapping->image.rows() != num_vertices_ || in.mapping->distance_sum.size() != num_vertices_)
      return invalidArgument(where + "mapping has " + std::to_string(in.mapping->image.rows()) +
                             " vertices, the mesh " + std::to_string(num_vertices_));
    render::Layer& layer = layers_[s];
    layer.image = in.image;
    layer.use_dbuffer = in.use_dbuffer;
    layer.local_cull = in.local.enabled;
    layer.view_weight = in.local.view_weight && S >= 2;  // one sticker: C / W does not depend on w
    layer.cull_cos = static_cast<float>(in.local.min_cos);
    dbufferSize(in.image->width(), in.image->height(), options_.dbuffer_max_side, layer.dbuffer_width,
                layer.dbuffer_height);
    std::optional<FacingStreams> facing;
    if (layer.usesFacing()) {
      if (Status st = validateLocalCull(in.local); !st) return invalidArgument(where + st.message());
      auto toward = towardLocalCameras(*in.mapping);
      if (!toward) return invalidArgument(where + toward.status().message());
      vertex_toward_[s] = std::move(toward).value();
      facing = FacingStreams{vertex_normals_, vertex_toward_[s]};
    }
    FLEXI_RETURN_IF_ERROR(buildLayerGeometry(faces_, layout(), *in.mapping, in.image->width(), in.image->height(),
                                             layer.dbuffer_width, layer.dbuffer_height, layer.geometry,
                                             kept_faces_[s], facing ? &*facing : nullptr));
  }
  FLEXI_RETURN_IF_ERROR(renderer.buildDBuffers(layers_));
  if (S >= 2) {
    // Feathering: per-vertex coverage of each sticker by the same visibility rule as its texels.
    for (size_t s = 0; s < S; ++s) {
      const Mapping& m = *stickers[s].mapping;
      vertex_xy_.resize(2 * static_cast<size_t>(num_vertices_));
      vertex_f_.resize(static_cast<size_t>(num_vertices_));
      for (int32_t v = 0; v < num_vertices_; ++v) {
        const bool finite = m.image.row(v).allFinite() && std::isfinite(m.distance_sum[v]);
        vertex_xy_[2 * v] = finite ? float(m.image(v, 0)) : -1.0f;  // outside the image: not covered
        vertex_xy_[2 * v + 1] = finite ? float(m.image(v, 1)) : -1.0f;
        vertex_f_[v] = finite ? float(m.distance_sum[v]) : 0.0f;
      }
      FLEXI_ASSIGN_OR_RETURN(std::vector<uint8_t> covered,
                             renderer.visible(static_cast<int>(s), vertex_xy_, vertex_f_));
      // The coverage the feathering ramps from includes the local culling, so that a sticker's
      // weight also fades toward its culled boundary (where its view turns grazing).
      if (layers_[s].local_cull)
        for (int32_t v = 0; v < num_vertices_; ++v)
          if (covered[v] && !(facingCos(&vertex_normals_[3 * v], &vertex_toward_[s][3 * v]) > layers_[s].cull_cos))
            covered[v] = 0;
      const std::vector<float> w = feather_->weights(covered, options_.feather);
      render::LayerGeometry& g = layers_[s].geometry;
      g.weight.resize(3 * kept_faces_[s].size());
      for (size_t i = 0; i < kept_faces_[s].size(); ++i)
        for (int k = 0; k < 3; ++k) g.weight[3 * i + k] = w[faces_(kept_faces_[s][i], k)];
    }
  }
  render::AtlasTarget target;
  target.width = width_;
  target.height = height_;
  target.base = base_ ? &*base_ : nullptr;
  target.base_color = options_.base_color;
  target.dilation = &dilation_;
  return renderer.paint(target, layers_);
}

Expected<render::PaintResult> paintAtlas(render::Renderer& renderer, const Mesh& mesh, const AtlasLayout& atlas,
                                         std::span<const StickerLayerInput> stickers, std::optional<LinearImage> base,
                                         const PaintOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(AtlasPainter painter, AtlasPainter::create(mesh, atlas, std::move(base), options));
  return painter.paint(renderer, stickers);
}

}  // namespace flexi
