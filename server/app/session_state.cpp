#include "server/app/session_state.h"

#include <algorithm>
#include <type_traits>

namespace flexi::server {
namespace {

Status fieldError(const std::string& field, const std::string& what) { return invalidArgument(field + ": " + what); }

Status checkPoint(const SurfacePoint& p, const MeshSize& mesh) {
  if (p.isVertex()) {
    if (p.vertex >= mesh.vertices)
      return fieldError("mesh.vertex", "vertex " + std::to_string(p.vertex) + " does not exist (the mesh has " +
                                           std::to_string(mesh.vertices) + ")");
  } else if (p.face >= mesh.faces) {
    return fieldError("mesh.face", "face " + std::to_string(p.face) + " does not exist (the mesh has " +
                                       std::to_string(mesh.faces) + ")");
  }
  return Status::ok();
}

// A constraint's new mesh point and image point (either may be the one it had), as they are used:
// barycentric coordinates renormalized (the edit keeps them as sent). An unchanged point in a face
// is renormalized again, as the constraint parser did when it read the point back.
Status moveConstraint(Constraint& c, const std::optional<SurfacePoint>& mesh,
                      const std::optional<Eigen::Vector2d>& image, const MeshSize& size) {
  Constraint moved = c;
  if (mesh) moved.mesh = *mesh;
  if (!moved.mesh.isVertex()) moved.mesh.bary = protocol::normalizedBary(moved.mesh.bary);
  if (image) moved.image = *image;
  FLEXI_RETURN_IF_ERROR(checkPoint(moved.mesh, size));
  c = moved;
  return Status::ok();
}

StickerSpec* findSticker(SessionState& s, const std::string& id) {
  for (StickerSpec& x : s.stickers)
    if (x.id == id) return &x;
  return nullptr;
}

template <class T>
constexpr bool kNamesASticker = !std::is_same_v<T, protocol::AddSticker> && !std::is_same_v<T, protocol::Undo> &&
                                !std::is_same_v<T, protocol::Redo>;

}  // namespace

void applyStickerOptions(const protocol::StickerOptions& o, StickerSpec& s) {
  if (o.name) s.name = *o.name;
  if (o.mask) s.mask = o.mask->value_or("");
  if (o.mode) s.mode = *o.mode;
  if (o.dbuffer) s.use_dbuffer = *o.dbuffer;
  if (o.local_cull) s.local.enabled = *o.local_cull;
  if (o.cull_cos) s.local.min_cos = *o.cull_cos;
}

Expected<EditOutcome> applyEdit(const SessionState& state, const protocol::EditOp& edit, const MeshSize& mesh,
                                const SessionLimits& limits) {
  EditOutcome out{state, {}, {}};
  SessionState& s = out.state;
  return std::visit(
      [&](const auto& e) -> Expected<EditOutcome> {
        using T = std::decay_t<decltype(e)>;
        if constexpr (std::is_same_v<T, protocol::Undo> || std::is_same_v<T, protocol::Redo>) {
          return invalidArgument(std::string(protocol::opName(edit)) + " is the history's (EditHistory::prepare)");
        } else if constexpr (std::is_same_v<T, protocol::AddSticker>) {
          // A malformed edit was refused as such (422) when decoded, whatever the limits; only a
          // valid one can be one too many (413).
          if (static_cast<int>(s.stickers.size()) >= limits.max_stickers)
            return resourceExhausted("a session holds at most " + std::to_string(limits.max_stickers) + " stickers");
          StickerSpec sticker;
          sticker.image = e.image;
          applyStickerOptions(e.options, sticker);
          sticker.id = "s" + std::to_string(s.next_id++);
          if (sticker.name.empty()) sticker.name = "Sticker " + std::to_string(s.stickers.size() + 1);
          out.created = sticker.id;
          s.stickers.push_back(std::move(sticker));
          return out;
        } else {
          static_assert(kNamesASticker<T>);
          StickerSpec* sticker = findSticker(s, e.sticker);
          if (!sticker) return fieldError("sticker", "no sticker \"" + e.sticker + "\" in this session");
          if constexpr (std::is_same_v<T, protocol::UpdateSticker>) {
            applyStickerOptions(e.options, *sticker);
            return out;
          } else if constexpr (std::is_same_v<T, protocol::RemoveSticker>) {
            std::erase_if(s.stickers, [&](const StickerSpec& x) { return x.id == e.sticker; });
            return out;
          } else if constexpr (std::is_same_v<T, protocol::MoveSticker>) {
            if (e.index < 0 || e.index >= static_cast<int64_t>(s.stickers.size()))
              return fieldError("index", "must be in [0, " + std::to_string(s.stickers.size()) + ")");
            const auto from =
                std::find_if(s.stickers.begin(), s.stickers.end(), [&](auto& x) { return x.id == e.sticker; });
            StickerSpec moved = std::move(*from);
            s.stickers.erase(from);
            s.stickers.insert(s.stickers.begin() + e.index, std::move(moved));
            return out;
          } else if constexpr (std::is_same_v<T, protocol::AddConstraint>) {
            ConstraintSpec c;
            FLEXI_RETURN_IF_ERROR(moveConstraint(c.constraint, e.mesh, e.image, mesh));  // validity before the limit
            if (static_cast<int>(sticker->constraints.size()) >= limits.max_constraints_per_sticker)
              return resourceExhausted("a sticker holds at most " + std::to_string(limits.max_constraints_per_sticker) +
                                       " constraints");
            c.id = "c" + std::to_string(s.next_id++);
            out.created = c.id;
            sticker->constraints.push_back(std::move(c));
            return out;
          } else {
            auto c = std::find_if(sticker->constraints.begin(), sticker->constraints.end(),
                                  [&](const ConstraintSpec& x) { return x.id == e.constraint; });
            if (c == sticker->constraints.end())
              return fieldError("constraint",
                                "no constraint \"" + e.constraint + "\" in sticker \"" + e.sticker + "\"");
            if constexpr (std::is_same_v<T, protocol::MoveConstraint>) {
              FLEXI_RETURN_IF_ERROR(moveConstraint(c->constraint, e.mesh, e.image, mesh));
              // Sticker and constraint in the key: one gesture moves one constraint.
              if (!e.drag.empty()) out.merge_key = e.sticker + "/" + e.constraint + "/" + e.drag;
              return out;
            } else {
              static_assert(std::is_same_v<T, protocol::DeleteConstraint>);
              sticker->constraints.erase(c);
              return out;
            }
          }
        }
      },
      edit);
}

EditHistory::EditHistory(SessionState initial, size_t max_states) : max_states_(std::max<size_t>(2, max_states)) {
  states_.push_back(std::make_shared<const SessionState>(std::move(initial)));
}

void EditHistory::push(SessionState state, const std::string& merge_key) {
  ++revision_;
  auto shared = std::make_shared<const SessionState>(std::move(state));
  // The next step of the same gesture, right after the previous one: it replaces that state, so
  // one undo takes the whole gesture back. Nothing was undone in between (that clears the key).
  if (!merge_key.empty() && merge_key == last_merge_key_ && cursor_ + 1 == states_.size() && cursor_ > 0) {
    states_[cursor_] = std::move(shared);
    return;
  }
  last_merge_key_ = merge_key;
  states_.resize(cursor_ + 1);  // what undo left to redo is gone
  states_.push_back(std::move(shared));
  if (states_.size() > max_states_) states_.erase(states_.begin());
  cursor_ = states_.size() - 1;
}

bool EditHistory::undo() {
  if (!canUndo()) return false;
  --cursor_;
  ++revision_;
  last_merge_key_.clear();
  return true;
}

bool EditHistory::redo() {
  if (!canRedo()) return false;
  ++cursor_;
  ++revision_;
  last_merge_key_.clear();
  return true;
}

Expected<PreparedEdit> EditHistory::prepare(const protocol::Edit& edit, const MeshSize& mesh,
                                            const SessionLimits& limits) const {
  PreparedEdit p;
  p.request = edit.request;
  if (!p.request.empty()) {
    if (const EditAnswer* seen = answerFor(p.request)) {
      p.kind = PreparedEdit::Kind::kRepeat;
      p.first = *seen;
      return p;
    }
  }
  const bool undo = std::holds_alternative<protocol::Undo>(edit.op);
  if (undo || std::holds_alternative<protocol::Redo>(edit.op)) {
    if (undo ? !canUndo() : !canRedo())
      return failedPrecondition(std::string("nothing to ") + (undo ? "undo" : "redo"));
    p.kind = undo ? PreparedEdit::Kind::kUndo : PreparedEdit::Kind::kRedo;
  } else {
    FLEXI_ASSIGN_OR_RETURN(p.outcome, applyEdit(current(), edit.op, mesh, limits));
    const auto* move = std::get_if<protocol::MoveConstraint>(&edit.op);
    p.drag = move && move->isDrag();
  }
  // The journal keeps the edit, request id included, so that it is remembered after a replay.
  p.edit = edit;
  return p;
}

EditAnswer EditHistory::commit(PreparedEdit edit) {
  if (edit.kind == PreparedEdit::Kind::kRepeat) return edit.first;
  EditAnswer answer;
  if (edit.kind == PreparedEdit::Kind::kApply) {
    answer.created = edit.outcome.created;
    push(std::move(edit.outcome.state), edit.outcome.merge_key);
  } else {
    const bool moved = edit.kind == PreparedEdit::Kind::kUndo ? undo() : redo();
    FLEXI_ASSERT(moved, "a prepared undo or redo found nothing to move to (the history changed since prepare)");
  }
  answer.revision = revision_;
  rememberRequest(edit.request, answer);
  return answer;
}

const EditAnswer* EditHistory::answerFor(const std::string& request) const {
  auto it = requests_.find(request);
  return it == requests_.end() ? nullptr : &it->second;
}

void EditHistory::rememberRequest(const std::string& request, const EditAnswer& answer) {
  if (request.empty() || !requests_.emplace(request, answer).second) return;
  request_order_.push_back(request);
  if (request_order_.size() > kRememberedRequests) {
    requests_.erase(request_order_.front());
    request_order_.pop_front();
  }
}

EditHistory::Snapshot EditHistory::snapshot() const {
  Snapshot s{states_, cursor_, revision_, last_merge_key_, {}};
  s.requests.reserve(request_order_.size());
  for (const std::string& r : request_order_) s.requests.emplace_back(r, requests_.at(r));
  return s;
}

Expected<EditHistory> EditHistory::restore(Snapshot s, size_t max_states) {
  if (s.states.empty()) return invalidArgument("a history has at least one state");
  if (s.cursor >= s.states.size())
    return invalidArgument("cursor " + std::to_string(s.cursor) + " is past the " + std::to_string(s.states.size()) +
                           " states");
  EditHistory h({}, max_states);
  h.states_ = std::move(s.states);
  h.cursor_ = s.cursor;
  h.revision_ = s.revision;
  h.last_merge_key_ = std::move(s.merge_key);
  // A smaller max_states than the writer's: the oldest states go, as pushes would have dropped them.
  while (h.states_.size() > h.max_states_ && h.cursor_ > 0) {
    h.states_.erase(h.states_.begin());
    --h.cursor_;
  }
  for (const auto& [request, answer] : s.requests) h.rememberRequest(request, answer);
  return h;
}

}  // namespace flexi::server
