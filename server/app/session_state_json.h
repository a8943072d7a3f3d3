#pragma once
// The JSON of a session's state (the "state" of the WebSocket messages and of the session
// description, ws_server_message.schema.json) and of its history's snapshots (what the store keeps
// beside the journal, session_store.h). The state code itself (session_state.h) holds no JSON.

#include <nlohmann/json.hpp>
#include <string_view>

#include "core/common/status.h"
#include "server/app/session_state.h"

namespace flexi::server {

nlohmann::json toJson(const SessionState& state);
/// kParseError "session state: …" naming what is wrong; sticker options as edits spell them
/// (protocol::stickerOptionsFromJson).
Expected<SessionState> sessionStateFromJson(const nlohmann::json& value);

/// The one-shot form for a caller that holds an edit as JSON and no history (the one-shot texture
/// route builds its state from constraint files): protocol::editFromJson, then applyEdit.
Expected<EditOutcome> applyEdit(const SessionState& state, const nlohmann::json& edit, const MeshSize& mesh,
                                const SessionLimits& limits = {});

/// The "v" of the snapshots toSnapshotJson writes; historyFromSnapshotJson reads this version only.
inline constexpr int kHistorySnapshotVersion = 1;

/// A history (EditHistory::snapshot) as a snapshot document: {"v": kHistorySnapshotVersion,
/// "revision", "cursor", "merge_key", "constraints", "stickers", "states", "requests"}. States
/// share their stickers and constraints through the "constraints" and "stickers" tables (a drag
/// step changes one constraint of one sticker), so a full history of drags costs about 0.3 KB per
/// state, not a whole state. Numbers are written so that they read back to the same doubles.
nlohmann::json toSnapshotJson(const EditHistory& history);
/// Restores toSnapshotJson()'s text, parsed with the bounded parser (core/common/json_parse.h).
/// kParseError "history snapshot: …" naming what is wrong: not JSON, an unknown version ("v"), a
/// missing or mistyped field, an index out of range. `max_states` as EditHistory::restore's.
Expected<EditHistory> historyFromSnapshotJson(std::string_view text,
                                              size_t max_states = EditHistory::kDefaultMaxStates);

}  // namespace flexi::server
