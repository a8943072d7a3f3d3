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
#include <deque>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "core/common/status.h"
#include "core/texturing/sticker_spec.h"

namespace flexi::server {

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

/// What an accepted edit answered; a repeat of its request id gets the same (EditHistory::prepare).
struct EditAnswer {
  uint64_t revision = 0;
  std::string created;  // id of the sticker or constraint the edit created, else empty
};

/// An edit checked against a history, ready to be journaled and committed (EditHistory::prepare).
struct PreparedEdit {
  enum class Kind {
    kApply,   // an edit of the state (applyEdit): pushes outcome.state
    kUndo,    // {"op": "undo"}
    kRedo,    // {"op": "redo"}
    kRepeat,  // its request id was accepted before: nothing to do, `first` is the answer
  };
  Kind kind = Kind::kApply;
  std::string request;       // the edit's "request" id, empty when none
  EditAnswer first;          // kRepeat: the first answer to this request id
  EditOutcome outcome;       // kApply: the new state, the id it created, its merge key
  std::string journal_json;  // what the journal keeps (all but kRepeat): the request id included
  bool drag = false;         // an image-side move_constraint (the painter previews during drags)
};

/// The states of a session, oldest first, and where it is: apply pushes (dropping what undo left
/// to redo), undo/redo move the cursor. Every change, undo and redo included, is one revision.
/// It also remembers the request ids of the last kRememberedRequests accepted edits and their
/// answers, so that a repeated request is answered, not applied again.
///
/// The one edit path: the live edit (LiveSession::edit) and the journal's replay (loading a
/// session) both run prepare() then commit() on each edit, so they cannot disagree. prepare() is
/// const (nothing changes until the caller has journaled the edit); commit() cannot fail.
///
/// Snapshots (toSnapshotJson / fromSnapshotJson) hold everything that decides the answer to the
/// next edit -- every state within max_states, the cursor, the merge key of the last push, the
/// revision and the remembered requests -- so a history restored from one is indistinguishable
/// from the one that wrote it. States are immutable and shared, so copying a history (to write its
/// snapshot on another thread) costs O(states + remembered requests) pointer and string copies.
class EditHistory {
 public:
  static constexpr size_t kDefaultMaxStates = 1000;
  /// Request ids remembered (LiveSession::edit), the oldest forgotten first.
  static constexpr size_t kRememberedRequests = 4096;

  explicit EditHistory(SessionState initial = {}, size_t max_states = kDefaultMaxStates);
  const SessionState& current() const { return *states_[cursor_]; }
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

  /// Checks one edit (as a client sent it, or as the journal kept it) against the current state:
  /// its request id (checkRequestId; a remembered one gives kRepeat), then undo / redo (no other
  /// fields; kFailedPrecondition "nothing to undo") or applyEdit. Errors as applyEdit's.
  Expected<PreparedEdit> prepare(const nlohmann::json& edit, const MeshSize& mesh,
                                 const SessionLimits& limits = {}) const;
  /// Applies a prepared edit (prepared on this history, unchanged since) as the next revision and
  /// remembers its request id; returns its answer. kRepeat changes nothing and returns `first`.
  EditAnswer commit(PreparedEdit edit);
  /// The answer remembered for a request id, or null.
  const EditAnswer* answerFor(const std::string& request) const;
  /// Every state kept (oldest first; the undo and redo steps and the current one).
  size_t stateCount() const { return states_.size(); }
  const SessionState& state(size_t i) const { return *states_.at(i); }

  /// The history as a snapshot document: {"v": kHistorySnapshotVersion, "revision", "cursor",
  /// "merge_key", "constraints", "stickers", "states", "requests"}. States share their stickers and
  /// constraints through the "constraints" and "stickers" tables (a drag step changes one
  /// constraint of one sticker), so a full history of drags costs about 0.3 KB per state, not a
  /// whole state. Numbers are written so that they read back to the same doubles.
  nlohmann::json toSnapshotJson() const;
  /// Restores toSnapshotJson()'s text, parsed with the bounded parser (core/common/json_parse.h).
  /// kParseError naming what is wrong: not JSON, an unknown version ("v"), a missing or mistyped
  /// field, an index out of range. `max_states` as the constructor's (the oldest states beyond it
  /// are dropped, as pushes would have).
  static Expected<EditHistory> fromSnapshotJson(std::string_view text, size_t max_states = kDefaultMaxStates);

 private:
  void rememberRequest(const std::string& request, const EditAnswer& answer);

  std::vector<std::shared_ptr<const SessionState>> states_;
  size_t cursor_ = 0;
  size_t max_states_;
  uint64_t revision_ = 0;
  std::string last_merge_key_;  // of the last push, cleared by undo / redo
  // Accepted request ids, oldest first in request_order_.
  std::unordered_map<std::string, EditAnswer> requests_;
  std::deque<std::string> request_order_;
};

/// The "v" of the snapshots toSnapshotJson writes; fromSnapshotJson reads this version only.
inline constexpr int kHistorySnapshotVersion = 1;

}  // namespace flexi::server
