#pragma once
// A known texture with strong structure for the painting ground truth (issue 3 "Proof"): colour
// ramps (u drives red/blue, v drives green), a checker that darkens every other cell, and rows of
// "text-like" glyph marks (3x5 bitmaps drawn from a hash) in every cell. Every feature is
// anti-aliased over `softness` texels so that resampling it through a photo and back is a fair
// test: a convention error (half-pixel offset, v flip, swapped axes) shows as a large drop in PSNR,
// while correct painting keeps the error down to the photo's own blur.
//
// Deterministic: the same options give the same bits on every platform (no std:: random engines).

#include <cstdint>

#include "core/image/image.h"

namespace flexi {

struct ProceduralTextureOptions {
  int width = 1024;         // texels
  int height = 512;         // texels
  double cell_size = 64.0;  // side of a checker cell, in texels (> 0)
  double glyph_unit = 5.0;  // side of one glyph bitmap pixel, in texels (> 0): glyphs are 3 x 5 units
  double softness = 2.5;    // width of the anti-aliased ramp of every edge, in texels (> 0)
  uint32_t seed = 1;        // chooses the glyph bitmaps
};

/// The texture as a LinearImage (linear light, opaque: alpha 1 everywhere). It is designed in sRGB
/// and converted with srgbToLinear. Sizes below 1 give an empty image.
LinearImage makeProceduralTexture(const ProceduralTextureOptions& options = {});

}  // namespace flexi
