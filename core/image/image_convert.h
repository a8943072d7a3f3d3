#pragma once
// Conversions between the two image representations of image.h, and resampling of a linear image
// (to bring an input mesh's existing texture to the atlas size).
//
// Preconditions (checked with FLEXI_ASSERT: violating one is a bug in the caller): images are
// non-empty and their pixel vectors hold exactly width * height * 4 values; target sizes are
// positive. All functions are pure and thread-safe.

#include "core/common/status.h"
#include "core/image/image.h"

namespace flexi {

/// sRGB RGBA8 straight alpha → linear RGBA16 premultiplied: each colour channel through
/// srgbToLinear (a 256-entry table of it), times alpha / 255, then rounded to 16 bits; alpha
/// v → round(v * 65535 / 255) (exactly v * 257).
LinearImage toLinear(const Image8& image);

/// Linear RGBA16 premultiplied → sRGB RGBA8 straight alpha: colour divided by alpha (clamped to
/// 1), linearToSrgb, quantize8; alpha quantize8(a). A fully transparent pixel (alpha 0) becomes
/// (0, 0, 0, 0). Exactly equal to evaluating those formulas in float for every pixel, with the
/// division done as C / A on the 16-bit values (no pow per channel: opaque pixels use a table of
/// all 65536 values, others image.h's encodeSrgb8).
Image8 toImage8(const LinearImage& image);

/// `image` resampled to width x height, each axis on its own (separable), on premultiplied values
/// (so transparent pixels do not bleed colour):
///   - shrinking an axis (new size < old): area averaging, output pixel i is the mean of the input
///     interval [i * s, (i + 1) * s), s = old / new, partial pixels weighted by their overlap;
///   - enlarging or keeping an axis: bilinear with OpenGL's pixel-centre convention, sample
///     position (i + 0.5) * s - 0.5 clamped to the edge (same size: an exact copy).
/// Rounds to nearest 16-bit. Memory: the result plus a few rows of floats.
LinearImage resizeLinear(const LinearImage& image, int width, int height);

/// A sticker mask applied to its photo: every pixel of `image` (all four premultiplied channels)
/// is multiplied by the mask's value m in [0, 1] at the same pixel, so that transparent parts are
/// not painted and partial ones weigh less in the blend. m is the mask's alpha when the mask has
/// any pixel that is not opaque (a cut-out), else its grey level as stored (the mean of the
/// sRGB-coded R, G, B: white paints, black does not). Errors: a mask of another size than the
/// image, or an empty one.
Status applyMask(LinearImage& image, const LinearImage& mask);

}  // namespace flexi
