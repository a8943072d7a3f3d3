#pragma once
// What a texturing session is made of, as data: its stickers (photo, mask, mode, visibility
// options, constraints), and the edits that change it. Pure functions, no engine and no I/O, so
// that the journal can be replayed exactly (an edit applied to the same state always gives the same
// state) and undo/redo is a matter of keeping states.
//
// Edits are JSON objects with an "op" (the WebSocket and REST messages carry them unchanged;
// protocol/schemas/edit.schema.json):
//   {"op": "add_sticker", "image": ASSET, "name"?: S, "mask"?: ASSET, "mode"?: M, "dbuffer"?: B,
//    "local_cull"?: B, "cull_cos"?: C}                                    → creates sticker "sN"
//   {"op": "update_sticker", "sticker": ID, any of name, mask (null clears), mode, dbuffer,
//    local_cull, cull_cos}
//   {"op": "remove_sticker", "sticker": ID}
//   {"op": "move_sticker", "sticker": ID, "index": I}                      → paint order
//   {"op": "add_constraint", "sticker": ID, "mesh": POINT, "image": [x, y]} → creates "cN"
//   {"op": "move_constraint", "sticker": ID, "constraint": ID, "mesh"?: POINT, "image"?: [x, y]}
//   {"op": "delete_constraint", "sticker": ID, "constraint": ID}
// POINT is {"vertex": v} or {"face": f, "bary": [b0, b1, b2]} (constraints.schema.json). Ids are
// unique within a session and never reused.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/mapping/constraint.h"
#include "core/visibility/local_culling.h"

namespace flexi::server {

struct ConstraintSpec {
  std::string id;  // "cN"
  Constraint constraint;
};

struct StickerSpec {
  std::string id;     // "sN"
  std::string name;   // for people; any text
  std::string image;  // asset id of the photo
  std::string mask;   // asset id of a mask image of the photo's size, or empty
  MappingMode mode = kDefaultMappingMode;
  bool use_dbuffer = true;
  LocalCullOptions local;
  std::vector<ConstraintSpec> constraints;
};

struct SessionState {
  std::vector<StickerSpec> stickers;  // paint order
  int64_t next_id = 1;                // the N of the next "sN" / "cN"
};

struct SessionLimits {
  int max_stickers = 16;                 // per session
  int max_constraints_per_sticker = 64;  // the engine is fastest below ~50
};

/// The mesh an edit's points must exist in.
struct MeshSize {
  int32_t vertices = 0, faces = 0;
};

struct EditOutcome {
  SessionState state;
  std::string created;    // id of the sticker or constraint the edit created, else empty
  std::string merge_key;  // move_constraint with "drag": its gesture (EditHistory::push), else empty
};

/// Longest "drag" gesture id of a move_constraint, in bytes.
inline constexpr size_t kMaxDragIdBytes = 64;
/// Longest "request" id of an edit (LiveSession::edit), in bytes.
inline constexpr size_t kMaxRequestIdBytes = 64;

/// Applies one edit. Errors (kInvalidArgument, kResourceExhausted): unknown op, missing or
/// wrongly typed fields, unknown ids, points outside the mesh, non-finite image positions,
/// limits; the message names the field. `state` is never modified.
Expected<EditOutcome> applyEdit(const SessionState& state, const nlohmann::json& edit, const MeshSize& mesh,
                                const SessionLimits& limits = {});

/// The form of an edit's optional "request" id (LiveSession::edit answers repeats): a string of 1
/// to kMaxRequestIdBytes bytes, else kInvalidArgument naming the field. OK when there is none.
Status checkRequestId(const nlohmann::json& edit);

nlohmann::json toJson(const SessionState& state);
Expected<SessionState> sessionStateFromJson(const nlohmann::json& value);

/// The states of a session, oldest first, and where it is: apply pushes (dropping what undo left
/// to redo), undo/redo move the cursor. Every change, undo and redo included, is one revision.
class EditHistory {
 public:
  explicit EditHistory(SessionState initial = {}, size_t max_states = 1000);
  const SessionState& current() const { return states_[cursor_]; }
  uint64_t revision() const { return revision_; }
  bool canUndo() const { return cursor_ > 0; }
  bool canRedo() const { return cursor_ + 1 < states_.size(); }
  /// A new current state. Successive pushes with the same non-empty `merge_key` (the moves of
  /// one drag gesture) make one undo step: each replaces the state the previous one pushed.
  /// Every push is a revision all the same.
  void push(SessionState state, const std::string& merge_key = {});
  /// false (and no change) when there is nothing to undo / redo.
  bool undo();
  bool redo();

 private:
  std::vector<SessionState> states_;
  size_t cursor_ = 0;
  size_t max_states_;
  uint64_t revision_ = 0;
  std::string last_merge_key_;  // of the last push, cleared by undo / redo
};

}  // namespace flexi::server
