#pragma once
// The CPU reference backend of the render interface (core/render/renderer.h): both D-Buffer
// passes and the painting on the fixed-point rasterizer of core/raster/triangle_raster.h, parallel
// over row bands (TBB). Deterministic: the result does not depend on the number of threads.

#include <memory>

#include "core/render/renderer.h"

namespace flexi::render {

/// threads: 0 = all hardware threads.
std::unique_ptr<Renderer> createCpuRenderer(int threads = 0);

}  // namespace flexi::render
