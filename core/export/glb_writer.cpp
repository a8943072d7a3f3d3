#include "core/export/glb_writer.h"

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>

#include <array>
#include <bit>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "core/export/export_input.h"
#include "core/export/vertex_split.h"
#include "core/mesh/smooth_normals.h"

namespace flexi {

namespace {

using Json = nlohmann::ordered_json;  // keeps the conventional key order (asset first) for readers of the file

constexpr uint32_t kGlbMagic = 0x46546C67;  // "glTF"
constexpr uint32_t kGlbVersion = 2;
constexpr uint32_t kJsonChunk = 0x4E4F534A;  // "JSON"
constexpr uint32_t kBinChunk = 0x004E4942;   // "BIN\0"
constexpr int kUnsignedShort = 5123, kUnsignedInt = 5125, kFloat = 5126;
constexpr int kArrayBuffer = 34962, kElementArrayBuffer = 34963;
constexpr int kTriangles = 4;
constexpr int kLinear = 9729, kLinearMipmapLinear = 9987, kClampToEdge = 33071;

// The split vertices' attributes as glTF stores them.
struct VertexData {
  int32_t count = 0;
  std::vector<float> positions;  // count * 3
  std::vector<float> uvs;        // count * 2
  std::vector<float> normals;    // count * 3, empty without normals
  std::vector<float> ids;        // count, the input vertex of each (GlbOptions::vertex_ids), else empty
};

Status checkOptions(const GlbOptions& o) {
  auto range = [](const char* name, int value, int lo, int hi) {
    if (value >= lo && value <= hi) return Status::ok();
    return invalidArgument(std::string("GlbOptions::") + name + " = " + std::to_string(value) + " is outside [" +
                           std::to_string(lo) + ", " + std::to_string(hi) + "]");
  };
  if (!o.draco) return Status::ok();
  FLEXI_RETURN_IF_ERROR(range("draco_position_bits", o.draco_position_bits, 1, 30));
  FLEXI_RETURN_IF_ERROR(range("draco_texcoord_bits", o.draco_texcoord_bits, 1, 30));
  FLEXI_RETURN_IF_ERROR(range("draco_normal_bits", o.draco_normal_bits, 2, 30));
  return range("draco_speed", o.draco_speed, 0, 10);
}

// Rounds to float32; values past its range would be undefined behaviour to convert.
Status toFloat(double value, const char* what, Eigen::Index row, float* out) {
  if (std::abs(value) > static_cast<double>(FLT_MAX))
    return invalidArgument(std::string(what) + " " + std::to_string(row) + " has a coordinate (" +
                           std::to_string(value) + ") beyond the float32 range glTF stores");
  *out = static_cast<float>(value);
  return Status::ok();
}

Expected<VertexData> gatherVertices(const Mesh& mesh, const TexCoords& uvs, const VertexSplit& split, bool normals,
                                    bool ids) {
  VertexData v;
  v.count = split.numVertices();
  const size_t n = static_cast<size_t>(v.count);
  if (ids) {
    constexpr int32_t kExactFloats = 1 << 24;  // every integer below this is a float32
    if (mesh.numVertices() > kExactFloats)
      return invalidArgument("GlbOptions::vertex_ids: " + std::to_string(mesh.numVertices()) +
                             " vertices, more than float32 ids can number exactly (2^24)");
    v.ids.resize(n);
    for (size_t s = 0; s < n; ++s) v.ids[s] = static_cast<float>(split.position[s]);
  }
  v.positions.resize(3 * n);
  v.uvs.resize(2 * n);
  for (size_t s = 0; s < n; ++s) {
    const Eigen::Index p = split.position[s], t = split.uv[s];
    for (int k = 0; k < 3; ++k)
      FLEXI_RETURN_IF_ERROR(toFloat(mesh.positions(p, k), "vertex", p, &v.positions[3 * s + k]));
    for (int k = 0; k < 2; ++k) FLEXI_RETURN_IF_ERROR(toFloat(uvs(t, k), "atlas UV", t, &v.uvs[2 * s + k]));
  }
  if (!normals) return v;
  v.normals.resize(3 * n);
  std::optional<Normals> smooth;  // computed only when some vertex needs it
  auto smoothNormal = [&](Eigen::Index p) {
    if (!smooth) smooth = smoothVertexNormals(mesh);
    return Eigen::RowVector3d(smooth->row(p));
  };
  const bool own = !split.normal.empty();
  for (size_t s = 0; s < n; ++s) {
    Eigen::RowVector3d normal;
    if (own) {
      normal = mesh.normals.row(split.normal[s]);
      const double length = normal.stableNorm();  // no overflow for huge but finite normals
      // glTF requires unit normals; a zero normal in the file has no direction to keep.
      normal =
          length > 0.0 && std::isfinite(length) ? Eigen::RowVector3d(normal / length) : smoothNormal(split.position[s]);
    } else {
      normal = smoothNormal(split.position[s]);
    }
    for (int k = 0; k < 3; ++k) v.normals[3 * s + k] = static_cast<float>(normal[k]);
  }
  return v;
}

void minMax(const float* xyz, size_t count, std::array<float, 3>* lo, std::array<float, 3>* hi) {
  lo->fill(std::numeric_limits<float>::infinity());
  hi->fill(-std::numeric_limits<float>::infinity());
  for (size_t i = 0; i < count; ++i)
    for (int k = 0; k < 3; ++k) {
      (*lo)[k] = std::min((*lo)[k], xyz[3 * i + k]);
      (*hi)[k] = std::max((*hi)[k], xyz[3 * i + k]);
    }
}

// The BIN chunk's layout: bufferViews are planned first (offsets 4-byte aligned) and their bytes
// are written straight into the finished GLB, which is allocated once. Copying the BIN chunk
// behind the JSON after the fact, or growing a vector, costs page faults that on a 1M-face mesh
// take longer than the rest of the export.
class BinLayout {
 public:
  using Fill = std::function<void(uint8_t* destination)>;  // writes exactly the view's bytes

  // Plans a bufferView of `size` bytes at the next 4-byte boundary; returns its index.
  int add(size_t size, int target, Fill fill) {
    const size_t offset = (size_ + 3) & ~size_t{3};
    Json view = {{"buffer", 0}, {"byteOffset", offset}, {"byteLength", size}};
    if (target != 0) view["target"] = target;
    views_.push_back(std::move(view));
    pieces_.push_back({offset, std::move(fill)});
    size_ = offset + size;
    return static_cast<int>(views_.size()) - 1;
  }
  int addBytes(const void* data, size_t size, int target) {
    return add(size, target, [data, size](uint8_t* out) { std::memcpy(out, data, size); });
  }
  size_t size() const { return size_; }  // unpadded
  Json& views() { return views_; }
  // Writes every view into `bin`, which is zero-filled and at least size() bytes long.
  void fill(uint8_t* bin) const {
    for (const Piece& p : pieces_) p.fill(bin + p.offset);
  }

 private:
  struct Piece {
    size_t offset;
    Fill fill;
  };
  std::vector<Piece> pieces_;
  size_t size_ = 0;
  Json views_ = Json::array();
};

Json accessor(int component_type, size_t count, const char* type) {
  return {{"componentType", component_type}, {"count", count}, {"type", type}};
}

Json vec3(const std::array<float, 3>& a) {
  // The float values exactly (every float is a double): validators compare min/max to the data.
  return Json::array({static_cast<double>(a[0]), static_cast<double>(a[1]), static_cast<double>(a[2])});
}

struct DracoResult {
  draco::EncoderBuffer buffer;
  int position_id = -1, texcoord_id = -1, normal_id = -1, id_id = -1;  // Draco unique attribute ids
  std::array<float, 3> min{}, max{};                                   // of the decoded positions
  bool sequential = false;                                             // fell back from edgebreaker
};

// Encodes once with the given method and decodes the result back. Returns false in *counts_kept
// when Draco's output has other vertex or face counts than its input.
Status encodeDracoOnce(const draco::Mesh& dm, const GlbOptions& o, bool sequential, DracoResult* out,
                       bool* counts_kept) {
  draco::Encoder encoder;
  encoder.SetSpeedOptions(o.draco_speed, o.draco_speed);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, o.draco_position_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::TEX_COORD, o.draco_texcoord_bits);
  encoder.SetAttributeQuantization(draco::GeometryAttribute::NORMAL, o.draco_normal_bits);
  if (sequential) encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  out->buffer.Clear();
  const draco::Status s = encoder.EncodeMeshToBuffer(dm, &out->buffer);
  if (!s.ok()) return failedPrecondition(std::string("Draco encoding failed: ") + s.error_msg());

  draco::DecoderBuffer in;
  in.Init(out->buffer.data(), out->buffer.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&in);
  if (!decoded.ok())
    return failedPrecondition("Draco cannot decode what it encoded: " + decoded.status().error_msg_string());
  const draco::Mesh& back = *decoded.value();
  *counts_kept = back.num_points() == dm.num_points() && back.num_faces() == dm.num_faces();
  if (!*counts_kept) return Status::ok();
  const draco::PointAttribute* position = back.GetAttributeByUniqueId(static_cast<uint32_t>(out->position_id));
  FLEXI_ASSERT(position != nullptr && position->num_components() == 3, "Draco lost the POSITION attribute");
  out->min.fill(std::numeric_limits<float>::infinity());
  out->max.fill(-std::numeric_limits<float>::infinity());
  for (draco::PointIndex p(0); p < back.num_points(); ++p) {
    float xyz[3];
    position->ConvertValue<float>(position->mapped_index(p), 3, xyz);
    for (int k = 0; k < 3; ++k) {
      out->min[k] = std::min(out->min[k], xyz[k]);
      out->max[k] = std::max(out->max[k], xyz[k]);
    }
  }
  out->sequential = sequential;
  return Status::ok();
}

Expected<DracoResult> encodeDraco(const VertexData& v, const Triangles& faces, const GlbOptions& o) {
  draco::Mesh dm;
  dm.set_num_points(static_cast<uint32_t>(v.count));
  dm.SetNumFaces(static_cast<size_t>(faces.rows()));
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    dm.SetFace(draco::FaceIndex(static_cast<uint32_t>(f)), {draco::PointIndex(static_cast<uint32_t>(faces(f, 0))),
                                                            draco::PointIndex(static_cast<uint32_t>(faces(f, 1))),
                                                            draco::PointIndex(static_cast<uint32_t>(faces(f, 2)))});
  auto add = [&](draco::GeometryAttribute::Type type, int components, const std::vector<float>& values) {
    draco::GeometryAttribute attribute;
    attribute.Init(type, nullptr, static_cast<uint8_t>(components), draco::DT_FLOAT32, false,
                   static_cast<int64_t>(sizeof(float)) * components, 0);
    const int id = dm.AddAttribute(attribute, /*identity_mapping=*/true, static_cast<uint32_t>(v.count));
    FLEXI_ASSERT(id >= 0, "draco::Mesh::AddAttribute failed");
    dm.attribute(id)->buffer()->Write(0, values.data(), values.size() * sizeof(float));
    return static_cast<int>(dm.attribute(id)->unique_id());
  };
  DracoResult result;
  result.position_id = add(draco::GeometryAttribute::POSITION, 3, v.positions);
  result.texcoord_id = add(draco::GeometryAttribute::TEX_COORD, 2, v.uvs);
  if (!v.normals.empty()) result.normal_id = add(draco::GeometryAttribute::NORMAL, 3, v.normals);
  // GENERIC attributes are not quantized: the ids come back exactly.
  if (!v.ids.empty()) result.id_id = add(draco::GeometryAttribute::GENERIC, 1, v.ids);

  bool counts_kept = false;
  // Sequential coding keeps the order of faces and points; edgebreaker reorders both.
  const bool sequential = o.draco_speed == 10 || o.vertex_ids;
  FLEXI_RETURN_IF_ERROR(encodeDracoOnce(dm, o, sequential, &result, &counts_kept));
  if (!counts_kept) FLEXI_RETURN_IF_ERROR(encodeDracoOnce(dm, o, /*sequential=*/true, &result, &counts_kept));
  if (!counts_kept)
    return failedPrecondition("Draco changed the vertex or face count of the mesh even with sequential coding");
  return result;
}

}  // namespace

Expected<std::vector<uint8_t>> writeTexturedGlb(const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs,
                                                const EncodedImage& texture, const GlbOptions& options) {
  static_assert(std::endian::native == std::endian::little, "the GLB writer copies little-endian memory");
  FLEXI_RETURN_IF_ERROR(checkTexturedMeshInput(mesh, uvs, face_uvs));
  FLEXI_RETURN_IF_ERROR(checkEncodedImage(texture));
  FLEXI_RETURN_IF_ERROR(checkOptions(options));

  const bool own_normals = options.normals && mesh.hasNormals();
  const VertexSplit split =
      splitVertices(mesh.faces, mesh.numVertices(), face_uvs, own_normals ? &mesh.face_normals : nullptr);
  FLEXI_ASSIGN_OR_RETURN(const VertexData vertices,
                         gatherVertices(mesh, uvs, split, options.normals, options.vertex_ids));
  const size_t count = static_cast<size_t>(vertices.count);
  const size_t num_indices = 3 * static_cast<size_t>(split.faces.rows());
  // 65535 is the primitive-restart value, never a valid index: below 65536 vertices it cannot occur.
  const bool short_indices = vertices.count < 65536;
  const int index_type = short_indices ? kUnsignedShort : kUnsignedInt;

  BinLayout bin;
  Json accessors = Json::array();
  Json attributes = Json::object();
  Json primitive = Json::object();
  auto addAccessor = [&](Json a) {
    accessors.push_back(std::move(a));
    return static_cast<int>(accessors.size()) - 1;
  };

  std::optional<DracoResult> draco;
  if (options.draco) {
    FLEXI_ASSIGN_OR_RETURN(draco, encodeDraco(vertices, split.faces, options));
    const int view = bin.addBytes(draco->buffer.data(), draco->buffer.size(), 0);
    primitive["indices"] = addAccessor(accessor(index_type, num_indices, "SCALAR"));
    Json position = accessor(kFloat, count, "VEC3");
    position["min"] = vec3(draco->min);
    position["max"] = vec3(draco->max);
    attributes["POSITION"] = addAccessor(std::move(position));
    Json ids = {{"POSITION", draco->position_id}};
    if (draco->normal_id >= 0) {
      attributes["NORMAL"] = addAccessor(accessor(kFloat, count, "VEC3"));
      ids["NORMAL"] = draco->normal_id;
    }
    attributes["TEXCOORD_0"] = addAccessor(accessor(kFloat, count, "VEC2"));
    ids["TEXCOORD_0"] = draco->texcoord_id;
    if (draco->id_id >= 0) {
      attributes["_VERTEX_ID"] = addAccessor(accessor(kFloat, count, "SCALAR"));
      ids["_VERTEX_ID"] = draco->id_id;
    }
    primitive["extensions"] = {{"KHR_draco_mesh_compression", {{"bufferView", view}, {"attributes", ids}}}};
  } else {
    const int32_t* corners = split.faces.data();  // row-major #F by 3: corners in face order
    Json index = accessor(index_type, num_indices, "SCALAR");
    index["bufferView"] = bin.add(num_indices * (short_indices ? 2 : 4), kElementArrayBuffer, [=](uint8_t* out) {
      for (size_t i = 0; i < num_indices; ++i) {
        if (short_indices) {
          const uint16_t value = static_cast<uint16_t>(corners[i]);
          std::memcpy(out + 2 * i, &value, 2);
        } else {
          const uint32_t value = static_cast<uint32_t>(corners[i]);
          std::memcpy(out + 4 * i, &value, 4);
        }
      }
    });
    primitive["indices"] = addAccessor(std::move(index));

    std::array<float, 3> lo, hi;
    minMax(vertices.positions.data(), count, &lo, &hi);
    Json position = accessor(kFloat, count, "VEC3");
    position["bufferView"] =
        bin.addBytes(vertices.positions.data(), vertices.positions.size() * sizeof(float), kArrayBuffer);
    position["min"] = vec3(lo);
    position["max"] = vec3(hi);
    attributes["POSITION"] = addAccessor(std::move(position));
    if (!vertices.normals.empty()) {
      Json normal = accessor(kFloat, count, "VEC3");
      normal["bufferView"] =
          bin.addBytes(vertices.normals.data(), vertices.normals.size() * sizeof(float), kArrayBuffer);
      attributes["NORMAL"] = addAccessor(std::move(normal));
    }
    Json texcoord = accessor(kFloat, count, "VEC2");
    texcoord["bufferView"] = bin.addBytes(vertices.uvs.data(), vertices.uvs.size() * sizeof(float), kArrayBuffer);
    attributes["TEXCOORD_0"] = addAccessor(std::move(texcoord));
    if (!vertices.ids.empty()) {
      Json id = accessor(kFloat, count, "SCALAR");
      id["bufferView"] = bin.addBytes(vertices.ids.data(), vertices.ids.size() * sizeof(float), kArrayBuffer);
      attributes["_VERTEX_ID"] = addAccessor(std::move(id));
    }
  }
  const int image_view = bin.addBytes(texture.bytes.data(), texture.bytes.size(), 0);

  primitive["attributes"] = std::move(attributes);
  primitive["material"] = 0;
  primitive["mode"] = kTriangles;

  Json gltf = Json::object();
  gltf["asset"] = {{"version", "2.0"}, {"generator", options.generator}};
  if (options.draco) {
    gltf["extensionsUsed"] = {"KHR_draco_mesh_compression"};
    gltf["extensionsRequired"] = {"KHR_draco_mesh_compression"};
  }
  gltf["scene"] = 0;
  gltf["scenes"] = Json::array({{{"nodes", {0}}}});
  gltf["nodes"] = Json::array({{{"mesh", 0}}});
  gltf["meshes"] = Json::array({{{"primitives", Json::array({std::move(primitive)})}}});
  Json material = {
      {"pbrMetallicRoughness",
       {{"baseColorTexture", {{"index", 0}, {"texCoord", 0}}}, {"metallicFactor", 0.0}, {"roughnessFactor", 1.0}}}};
  if (options.double_sided) material["doubleSided"] = true;
  gltf["materials"] = Json::array({std::move(material)});
  gltf["textures"] = Json::array({{{"sampler", 0}, {"source", 0}}});
  gltf["samplers"] = Json::array(
      {{{"magFilter", kLinear}, {"minFilter", kLinearMipmapLinear}, {"wrapS", kClampToEdge}, {"wrapT", kClampToEdge}}});
  gltf["images"] = Json::array({{{"bufferView", image_view}, {"mimeType", texture.mime_type}}});
  gltf["accessors"] = std::move(accessors);
  gltf["bufferViews"] = std::move(bin.views());
  gltf["buffers"] = Json::array({{{"byteLength", bin.size()}}});

  std::string json = gltf.dump(-1, ' ', false, Json::error_handler_t::replace);
  json.resize((json.size() + 3) & ~size_t{3}, ' ');
  const size_t bin_padded = (bin.size() + 3) & ~size_t{3};
  const uint64_t total = 12 + 8 + json.size() + 8 + bin_padded;
  if (total > std::numeric_limits<uint32_t>::max())
    return resourceExhausted("the GLB would be " + std::to_string(total) + " bytes, more than the format's 4 GiB");

  std::vector<uint8_t> glb(total, 0);  // zeros: the BIN padding and the gaps between views
  uint8_t* out = glb.data();
  auto put32 = [&out](uint32_t value) {
    std::memcpy(out, &value, 4);  // GLB is little-endian, as is every platform we build for
    out += 4;
  };
  put32(kGlbMagic);
  put32(kGlbVersion);
  put32(static_cast<uint32_t>(total));
  put32(static_cast<uint32_t>(json.size()));
  put32(kJsonChunk);
  std::memcpy(out, json.data(), json.size());
  out += json.size();
  put32(static_cast<uint32_t>(bin_padded));
  put32(kBinChunk);
  bin.fill(out);
  FLEXI_ASSERT(static_cast<size_t>(out - glb.data()) + bin_padded == total, "GLB size bookkeeping");
  return glb;
}

Status writeTexturedGlbFile(const std::string& path, const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs,
                            const EncodedImage& texture, const GlbOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(const std::vector<uint8_t> glb, writeTexturedGlb(mesh, uvs, face_uvs, texture, options));
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "wb"), &std::fclose);
  if (!f) return ioError(path + ": cannot open for writing");
  if (std::fwrite(glb.data(), 1, glb.size(), f.get()) != glb.size() || std::fflush(f.get()) != 0)
    return ioError(path + ": write failed");
  return Status::ok();
}

}  // namespace flexi
