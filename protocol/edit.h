#pragma once
// One edit of a session as typed data (protocol/schemas/edit.schema.json): what a client asks
// for, decoded and checked in itself (protocol/edit_json.h), before anything looks at a session.
// What needs the session -- that ids exist, that points exist in the mesh, an index below the
// number of stickers, the limits -- is checked where the edit is applied
// (server/app/session_state.h). No JSON here, so that the session's state code holds none.
//
// Values are kept as the client sent them (a mesh point's barycentric coordinates too: applying
// the edit renormalizes them), so that the journal, which keeps edits in this form, writes what
// was sent and replays to the same states.

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <variant>

#include "core/mapping/constraint.h"
#include "core/mesh/surface_point.h"

namespace flexi::protocol {

/// Longest "drag" gesture id of a move_constraint, in bytes.
inline constexpr size_t kMaxDragIdBytes = 64;
/// Longest "request" id of an edit, in bytes.
inline constexpr size_t kMaxRequestIdBytes = 64;
/// Longest sticker "name", in bytes of UTF-8.
inline constexpr size_t kMaxStickerNameBytes = 200;

/// The options add_sticker and update_sticker share; absent fields leave the sticker's value.
struct StickerOptions {
  std::optional<std::string> name;                 // at most kMaxStickerNameBytes
  std::optional<std::optional<std::string>> mask;  // an asset id; the inner one empty: "mask": null, no mask
  std::optional<MappingMode> mode;
  std::optional<bool> dbuffer;     // "dbuffer"
  std::optional<bool> local_cull;  // "local_cull"
  std::optional<double> cull_cos;  // "cull_cos", in [-1, 1)
  bool operator==(const StickerOptions&) const = default;
};

struct AddSticker {
  std::string image;  // asset id, not empty
  StickerOptions options;
  bool operator==(const AddSticker&) const = default;
};
struct UpdateSticker {
  std::string sticker;
  StickerOptions options;
  bool operator==(const UpdateSticker&) const = default;
};
struct RemoveSticker {
  std::string sticker;
  bool operator==(const RemoveSticker&) const = default;
};
struct MoveSticker {
  std::string sticker;
  int64_t index = 0;  // any integer; the session checks it is below its number of stickers
  bool operator==(const MoveSticker&) const = default;
};
/// The same point, bit for bit (SurfacePoint has no operator==).
inline bool samePoint(const SurfacePoint& a, const SurfacePoint& b) {
  return a.vertex == b.vertex && a.face == b.face && a.bary == b.bary;
}

struct AddConstraint {
  std::string sticker;
  SurfacePoint mesh;  // checked in itself (bary in [0, 1], sum 1 within 1e-6), not against a mesh
  Eigen::Vector2d image = Eigen::Vector2d::Zero();  // finite
  bool operator==(const AddConstraint& o) const {
    return sticker == o.sticker && samePoint(mesh, o.mesh) && image == o.image;
  }
};
struct MoveConstraint {
  std::string sticker, constraint;
  std::optional<SurfacePoint> mesh;  // at least one of mesh and image
  std::optional<Eigen::Vector2d> image;
  std::string drag;  // the gesture this move belongs to (1 to kMaxDragIdBytes), empty when none
  /// A move of the image point alone: the painter previews at half resolution during drags.
  bool isDrag() const { return image && !mesh; }
  bool operator==(const MoveConstraint& o) const {
    return sticker == o.sticker && constraint == o.constraint && mesh.has_value() == o.mesh.has_value() &&
           (!mesh || samePoint(*mesh, *o.mesh)) && image == o.image && drag == o.drag;
  }
};
struct DeleteConstraint {
  std::string sticker, constraint;
  bool operator==(const DeleteConstraint&) const = default;
};
struct Undo {
  bool operator==(const Undo&) const = default;
};
struct Redo {
  bool operator==(const Redo&) const = default;
};

using EditOp = std::variant<AddSticker, UpdateSticker, RemoveSticker, MoveSticker, AddConstraint, MoveConstraint,
                            DeleteConstraint, Undo, Redo>;

/// The envelope: an op and the request id any op may carry (a repeat of an accepted one is
/// answered, not applied again: server/app/session_state.h, EditHistory).
struct Edit {
  EditOp op;
  std::string request;  // 1 to kMaxRequestIdBytes bytes, empty when none
  bool operator==(const Edit&) const = default;
};

/// The barycentric coordinates a checked point is used with: what the parser read (each in [0, 1]
/// within 1e-9, summing to 1 within 1e-6) clipped at 0 and divided by its sum. Defined beside the
/// constraint parser (constraints_json.cpp), which applies it to the points of constraint files.
Eigen::Vector3d normalizedBary(const Eigen::Vector3d& bary);

/// The op's name as the protocol spells it ("add_sticker", …, "undo", "redo").
const char* opName(const EditOp& op);  // defined in edit_json.cpp, beside the names it reads

}  // namespace flexi::protocol
