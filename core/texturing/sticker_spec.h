#pragma once
// What the texturing engine paints, as plain data: stickers in paint order, each a photo (an asset
// id, resolved by the caller's loader), an optional mask, a mapping mode, visibility options and
// its constraints. The server's sessions (server/app/session_state.h) hold and edit these; the
// engine (texturing_engine.h) only reads them.

#include <string>
#include <vector>

#include "core/mapping/constraint.h"
#include "core/visibility/local_culling.h"

namespace flexi {

struct ConstraintSpec {
  std::string id = {};  // "cN" in a session; any unique text elsewhere
  Constraint constraint = {};
  bool operator==(const ConstraintSpec&) const = default;
};

struct StickerSpec {
  std::string id = {};     // "sN" in a session; any unique text elsewhere
  std::string name = {};   // for people; any text
  std::string image = {};  // asset id of the photo
  std::string mask = {};   // asset id of a mask image of the photo's size, or empty
  MappingMode mode = kDefaultMappingMode;
  bool use_dbuffer = true;
  LocalCullOptions local = {};
  std::vector<ConstraintSpec> constraints = {};
  bool operator==(const StickerSpec&) const = default;
};

}  // namespace flexi
