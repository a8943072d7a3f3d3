#pragma once
// The WebSocket protocol flexistickers.v1 on /v1/sessions/{id}/ws (protocol/README.md): the
// upgrade (path, bearer token as header or ?access_token=, subprotocol), the join (progress while
// the session is built, then hello, the mesh frame and the current atlas frame), the messages
// (edits with their ack before the state broadcast, get_mapping, ping), frames to every joined
// client, and the close of a deleted session (4404). Runs on the transport's worker pool; the
// transport knows nothing of it beyond WebSocketHandler.

#include <memory>
#include <string>

#include "protocol/wire.h"
#include "server/app/session_manager.h"
#include "server/transport/handler.h"

namespace flexi::server {

/// The close code of a deleted session (protocol/wire.h).
inline constexpr uint16_t kSessionDeletedCloseCode = protocol::kCloseSessionDeleted;
/// The close code of a session owned by another node (protocol/wire.h): reconnect.
inline constexpr uint16_t kSessionMovedCloseCode = protocol::kCloseSessionMoved;

/// The handler for Server's WebSocket side. `bearer_token` empty: no token needed.
std::shared_ptr<WebSocketHandler> makeSessionSocket(SessionManager& sessions, std::string bearer_token);

}  // namespace flexi::server
