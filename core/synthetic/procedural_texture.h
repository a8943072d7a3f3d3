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
#include <string>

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

/// The print of the demo mug (core/synthetic/mug_scene.h): a texture in the mug model's UV layout.
/// Inside `print` (the unwrapped outside of the body) a white glaze with a teal stripe along the rim
/// and the base, a pattern of pale dots all around, a "sticker" logo (a rounded square with a peeled
/// corner and a star) and two centred lines of text (line1 large, navy; line2 smaller, coral) in
/// the stroke font of core/synthetic/text_raster.h; everywhere else (inside, rim, bottoms, handle)
/// a plain teal glaze. The print is laid out isometrically in texels, text upright with v down.
struct MugTextureOptions {
  int width = 2048;   // texels
  int height = 2048;  // texels
  // The print's rectangle in normalized texture coordinates: u around the mug, v0 at the rim.
  double print_u0 = 0.0, print_v0 = 0.0, print_u1 = 1.0, print_v1 = 0.38;
  double text_center_u = 0.5;                  // where the text and logo are centred around the mug (u)
  std::string line1 = "FlexiStickers";         // large line
  std::string line2 = "texture from a photo";  // small line under it
  double line1_cap = 0.09;                     // cap height of line1, fraction of the print's height
  double line2_cap = 0.05;                     // cap height of line2, fraction of the print's height
  double softness = 1.5;                       // anti-aliased edge ramp, texels (> 0)
};

/// Linear light, opaque. Sizes below 1 give an empty image.
LinearImage makeMugTexture(const MugTextureOptions& options = {});

}  // namespace flexi
