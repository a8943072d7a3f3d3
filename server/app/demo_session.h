#pragma once
// The demo session a server creates on its first start with an empty store (paper Fig. 12): the
// straight mug model of core/synthetic/mug_scene.h (its own UVs, which the server reuses as the
// atlas), a synthetic perspective "photo" from slightly above of a wider, shorter, flared mug
// carrying a printed text (core/synthetic/procedural_texture.h makeMugTexture), and the scene's 8
// constraints on the printed side already placed, so that the atlas is painted the moment a client
// joins.

#include <string>

#include "core/common/status.h"
#include "core/image/image.h"
#include "core/synthetic/photo_render.h"
#include "server/app/session_manager.h"

namespace flexi::server {

/// Creates it; returns the session id. The sticker "Mug photo" carries demoSilhouetteMask(photo)
/// as its mask, so that the backdrop around the photographed mug is never painted.
Expected<std::string> createDemoSession(SessionManager& sessions);

/// The demo photo's silhouette mask, the photo's size, opaque grey (add_sticker's "mask": its grey
/// level is used): white where the object covers every sample of the pixel, black elsewhere, then
/// eroded by `erode` pixels (a (2 erode + 1)² square; pixels outside the photo count as background)
/// so that neither the anti-aliased rim nor its neighbours, which the painter's filtered lookups
/// reach, are painted.
Image8 demoSilhouetteMask(const SyntheticPhoto& photo, int erode = 2);

}  // namespace flexi::server
