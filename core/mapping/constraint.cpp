#include "core/mapping/constraint.h"

namespace flexi {

const char* toString(MappingMode mode) {
  switch (mode) {
    case MappingMode::kAffine:
      return "affine";
    case MappingMode::kSimilarity:
      return "similarity";
    case MappingMode::kGlobalAffine:
      return "global-affine";
    case MappingMode::kGlobalPerspective:
      return "global-perspective";
  }
  return "unknown";
}

bool parseMappingMode(const std::string& name, MappingMode* mode) {
  for (MappingMode m :
       {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine, MappingMode::kGlobalPerspective})
    if (name == toString(m)) {
      *mode = m;
      return true;
    }
  return false;
}

int minimumConstraints(MappingMode mode) { return mode == MappingMode::kGlobalPerspective ? 6 : 3; }

}  // namespace flexi
