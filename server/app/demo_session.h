#pragma once
// The demo session a server creates on its first start with an empty store: the procedural
// model of core/synthetic/photo_scene.h (a capped cylinder), a synthetic perspective "photo" of a
// differently shaped (tapered, bent) object carrying a procedural texture, and the scene's 12
// constraints already placed, so that the atlas is painted the moment a client joins.

#include <string>

#include "core/common/status.h"
#include "server/app/session_manager.h"

namespace flexi::server {

/// Creates it; returns the session id.
Expected<std::string> createDemoSession(SessionManager& sessions);

}  // namespace flexi::server
