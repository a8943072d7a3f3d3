#pragma once
// POST /v1/texture (protocol/openapi.json): one shot, no session. A multipart/form-data body with
// "mesh" (a mesh file), one or more "image" and as many "constraints" (constraint-set JSON, paired
// in order), optional "atlas_size", "mode" and "draco"; the answer is the textured model as a GLB.
// Every limit of the session routes applies (faces, stickers, constraints, image pixels).

#include "server/app/session_manager.h"
#include "server/transport/handler.h"

namespace flexi::server {

/// The answer to one POST /v1/texture: 200 model/gltf-binary with X-Painted-Texels, or a problem
/// (400 malformed form, 413 over a limit, 415 not multipart, 422 a constraint set or a sticker the
/// engine cannot paint). Thread-safe: nothing is shared between calls but `sessions`' options.
Response textureOneShot(const Request& req, const SessionManager& sessions);

}  // namespace flexi::server
