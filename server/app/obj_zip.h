#pragma once
// The textured model as one download: a ZIP of model.obj, model.mtl and model.png
// (core/export/textured_obj_writer.h writes the three files; GET /v1/sessions/{id}/model.zip).

#include <string>

#include "core/atlas/atlas.h"
#include "core/common/status.h"
#include "core/image/image.h"
#include "core/mesh/mesh.h"

namespace flexi::server {

/// Errors: encoding or writing failures (kIoError: the OBJ writer writes into a private temporary
/// directory, read back and removed).
Expected<std::string> texturedObjZip(const Mesh& mesh, const Atlas& atlas, const Image8& image);

}  // namespace flexi::server
