#pragma once
// What a texturing session is made of, as data: its stickers (photo, mask, mode, visibility
// options, constraints), and the edits that change it. Pure functions, no engine and no I/O, so
// that the journal can be replayed exactly (an edit applied to the same state always gives the same
// state) and undo/redo is a matter of keeping states.
//
// Edits are typed (protocol/edit.h), decoded where they arrive (protocol/edit_json.h: the
// WebSocket and REST messages, the journal); here they are checked against the state: that ids
// exist, that points exist in the mesh, the paint-order index, the limits.
//   AddSticker                  → creates sticker "sN"
//   UpdateSticker               any of name, mask (cleared), mode, dbuffer, local_cull, cull_cos
//   RemoveSticker, MoveSticker  (index: paint order)
//   AddConstraint               → creates "cN"
//   MoveConstraint              mesh and/or image; a drag gesture id merges undo steps
//   DeleteConstraint
// Ids are unique within a session and never reused. The JSON of states and of history snapshots
// is session_state_json.h's.

#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "core/common/status.h"
#include "core/texturing/sticker_spec.h"
#include "protocol/edit.h"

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

using protocol::kMaxDragIdBytes;
using protocol::kMaxRequestIdBytes;

/// Applies one edit of the state (any op but Undo and Redo, which are the history's: those give
/// kInvalidArgument). Errors (kInvalidArgument, kResourceExhausted) are what needs the state:
/// unknown sticker or constraint ids, points outside the mesh, an index outside the paint order,
/// the limits; the message names the field. `state` is never modified.
Expected<EditOutcome> applyEdit(const SessionState& state, const protocol::EditOp& edit, const MeshSize& mesh,
                                const SessionLimits& limits = {});

/// Sets the options given on a sticker (they were checked when decoded).
void applyStickerOptions(const protocol::StickerOptions& options, StickerSpec& sticker);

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
  std::string request;  // the edit's "request" id, empty when none
  EditAnswer first;     // kRepeat: the first answer to this request id
  EditOutcome outcome;  // kApply: the new state, the id it created, its merge key
  protocol::Edit edit;  // what the journal keeps (all but kRepeat; protocol::toJson): request id included
  bool drag = false;    // an image-side move_constraint (the painter previews during drags)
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
/// Snapshots (snapshot() / restore(); session_state_json.h writes them as JSON) hold everything that decides the answer
/// to the next edit -- every state within max_states, the cursor, the merge key of the last push, the revision and the
/// remembered requests -- so a history restored from one is indistinguishable from the one that wrote it. States are
/// immutable and shared, so copying a history (to write its snapshot on another thread) costs O(states + remembered
/// requests) pointer and string copies.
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

  /// Checks one decoded edit (as a client sent it, or as the journal kept it) against the current
  /// state: its request id (a remembered one gives kRepeat), then undo / redo
  /// (kFailedPrecondition "nothing to undo") or applyEdit. Errors as applyEdit's.
  Expected<PreparedEdit> prepare(const protocol::Edit& edit, const MeshSize& mesh,
                                 const SessionLimits& limits = {}) const;
  /// Applies a prepared edit (prepared on this history, unchanged since) as the next revision and
  /// remembers its request id; returns its answer. kRepeat changes nothing and returns `first`.
  EditAnswer commit(PreparedEdit edit);
  /// The answer remembered for a request id, or null.
  const EditAnswer* answerFor(const std::string& request) const;
  /// Every state kept (oldest first; the undo and redo steps and the current one).
  size_t stateCount() const { return states_.size(); }
  const SessionState& state(size_t i) const { return *states_.at(i); }

  /// Everything a snapshot keeps (see the class comment), states shared, not copied.
  struct Snapshot {
    std::vector<std::shared_ptr<const SessionState>> states;  // oldest first, at least one
    size_t cursor = 0;                                        // below states.size()
    uint64_t revision = 0;
    std::string merge_key;
    std::vector<std::pair<std::string, EditAnswer>> requests;  // oldest first
  };
  Snapshot snapshot() const;
  /// The history a snapshot() describes. kInvalidArgument when it has no state or its cursor is
  /// past them. `max_states` as the constructor's (the oldest states beyond it are dropped, as
  /// pushes would have); request ids remembered as commit() would have.
  static Expected<EditHistory> restore(Snapshot snapshot, size_t max_states = kDefaultMaxStates);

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

}  // namespace flexi::server
