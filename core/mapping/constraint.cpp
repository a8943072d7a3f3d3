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
    case MappingMode::kPerspective:
      return "perspective";
    case MappingMode::kAuto:
      return "auto";
  }
  return "unknown";
}

Expected<MappingMode> parseMappingMode(std::string_view name) {
  std::string names;
  for (MappingMode m : kAllMappingModes) {
    if (name == toString(m)) return m;
    names += (names.empty() ? "" : ", ") + std::string(toString(m));
  }
  std::string shown(name.substr(0, 64));
  for (char& c : shown)
    if (static_cast<unsigned char>(c) < 0x20 || c == '"') c = '?';
  return invalidArgument("expected one of " + names + ", got \"" + shown + "\"");
}

int minimumConstraints(MappingMode mode) { return mode == MappingMode::kGlobalPerspective ? 6 : 3; }

}  // namespace flexi
