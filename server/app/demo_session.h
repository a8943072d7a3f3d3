#pragma once
// The demo session a server creates on its first start with an empty store (paper Fig. 12): the
// straight mug model of core/synthetic/mug_scene.h (its own UVs, which the server reuses as the
// atlas), a synthetic perspective "photo" from slightly above of a wider, shorter, flared mug
// carrying a printed text (core/synthetic/procedural_texture.h makeMugTexture), and the scene's 8
// constraints on the printed side already placed, so that the atlas is painted the moment a client
// joins.

#include <string>

#include "core/common/status.h"
#include "server/app/session_manager.h"

namespace flexi::server {

/// Creates it; returns the session id.
Expected<std::string> createDemoSession(SessionManager& sessions);

}  // namespace flexi::server
