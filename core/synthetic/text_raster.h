#pragma once
// Anti-aliased coverage masks of strokes, discs and text for the synthetic textures (the demo mug's
// print, core/synthetic/procedural_texture.h): a small built-in stroke font (no font files) whose
// glyphs are polylines of round-capped strokes, drawn as the distance to the nearest stroke
// segment with a linear ramp `softness` texels wide at the stroke's edge.
//
// Font units: cap height 10, x-height 6.5, baseline y = 0, y up, descenders down to -3.5. The font
// covers ASCII letters, digits, space and . , : ; ! ? ' " - + / ( ) & *; any other character is drawn
// as a hollow box. Mask coordinates are texels, x right, y down, texel (i, j) centred at
// (i + 0.5, j + 0.5).
//
// Deterministic: the same calls give the same bits on every platform.

#include <Eigen/Core>
#include <string_view>
#include <vector>

namespace flexi {

/// Coverage in [0, 1] per texel, row-major.
struct CoverageMask {
  int width = 0, height = 0;
  std::vector<float> alpha;  // width * height

  CoverageMask() = default;
  CoverageMask(int w, int h) : width(w), height(h), alpha(static_cast<size_t>(w) * h, 0.0f) {}
  float at(int i, int j) const { return alpha[static_cast<size_t>(j) * width + i]; }
  /// Sum of the coverage over the texels of [x0, x1) x [y0, y1) (clipped to the mask).
  double sum(int x0, int y0, int x1, int y1) const;
};

/// One straight stroke segment of a glyph, in font units.
struct StrokeSegment {
  Eigen::Vector2d a, b;
};

/// The segments of `text` laid out on one line, baseline from x = 0, in font units (y up); glyphs
/// are `tracking` font units apart (on top of their own side bearings). Sets *advance (when not
/// null) to the width of the line.
std::vector<StrokeSegment> layoutText(std::string_view text, double tracking = 1.5, double* advance = nullptr);

struct TextStyle {
  double cap_height = 40.0;    // height of a capital letter, texels (> 0)
  double stroke_width = 0.16;  // stroke thickness as a fraction of the cap height (> 0)
  double tracking = 0.15;      // extra space between glyphs as a fraction of the cap height
  double softness = 1.5;       // width of the anti-aliased edge ramp, texels (> 0)
};

/// Width of `text` in texels when drawn with `style` (strokes' round caps not included).
double textWidth(std::string_view text, const TextStyle& style);

/// Draws `text` into `mask` (coverage combined by max) with its baseline's left end at texel
/// position (x, y), y down; letters stand upright (their tops at smaller y).
void drawText(CoverageMask& mask, std::string_view text, double x, double y, const TextStyle& style);

/// A round-capped stroke from a to b, `width` texels thick (max-combined).
void drawStroke(CoverageMask& mask, const Eigen::Vector2d& a, const Eigen::Vector2d& b, double width, double softness);
/// A filled disc (max-combined).
void drawDisc(CoverageMask& mask, const Eigen::Vector2d& centre, double radius, double softness);

}  // namespace flexi
