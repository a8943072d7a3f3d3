#pragma once
// Gutter dilation: every atlas texel outside the charts takes the colour of the nearest chart
// texel, so bilinear filtering and mip-mapping in viewers never blend in the empty background
// at chart borders (seams).

#include <cstdint>
#include <vector>

#include "core/paint/layer_geometry.h"

namespace flexi {

/// width * height flags: 1 where the centre of the texel lies in some atlas triangle (the same
/// rasterization rule the painting uses), 0 elsewhere.
std::vector<uint8_t> atlasCoverage(const AtlasLayout& atlas);

/// For each texel: itself when covered, else the nearest covered texel in 8-connected steps
/// (chessboard distance; ties by scan order), -1 when nothing is covered. Sources are covered
/// texels, which are never dilated themselves (the render interface's requirement).
std::vector<int32_t> dilationMap(const std::vector<uint8_t>& covered, int width, int height);

}  // namespace flexi
