#include "core/synthetic/procedural_texture.h"

#include <algorithm>
#include <cmath>

namespace flexi {

namespace {

// An integer mix with full avalanche (xor-shift / multiply rounds); any good mix would do, the
// texture only needs glyphs that look random and are the same everywhere.
uint32_t mix(uint32_t h) {
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  h *= 0x846ca68bu;
  h ^= h >> 16;
  return h;
}
uint32_t hash3(uint32_t seed, int32_t a, int32_t b) {
  return mix(seed * 0x9e3779b9u ^ mix(static_cast<uint32_t>(a) * 0x85ebca6bu ^ mix(static_cast<uint32_t>(b))));
}

// Coverage of the interval [a, b] at x with a linear ramp `soft` wide centred on each end: the
// coverages of two abutting intervals sum to exactly 1 across their shared end.
double ramp(double x, double a, double b, double soft) {
  return std::clamp(std::min(x - a, b - x) / soft + 0.5, 0.0, 1.0);
}

// Glyph layout in glyph units: glyphs are 3 x 5 units on a pitch of 4 x 7 (one blank column, two
// blank rows between lines); one glyph in five is a space between "words".
constexpr int kGlyphW = 3, kGlyphH = 5, kPitchW = 4, kPitchH = 7;

bool unitOn(uint32_t seed, int i, int j) {
  if (i < 0 || j < 0) return false;
  const int gx = i / kPitchW, col = i % kPitchW;
  const int line = j / kPitchH, row = j % kPitchH;
  if (col >= kGlyphW || row >= kGlyphH) return false;
  if (hash3(seed ^ 0x5bd1e995u, line, gx) % 5 == 0) return false;  // a space
  const uint32_t bits = hash3(seed, line, gx);
  return (bits >> (row * kGlyphW + col)) & 1u;
}

}  // namespace

LinearImage makeProceduralTexture(const ProceduralTextureOptions& o) {
  LinearImage img;
  if (o.width < 1 || o.height < 1) return img;
  img.width = o.width;
  img.height = o.height;
  img.rgba.resize(static_cast<size_t>(o.width) * o.height * 4);
  const double soft = std::max(1e-6, o.softness);
  const double cell = std::max(1e-6, o.cell_size);
  const double unit = std::max(1e-6, o.glyph_unit);
  for (int j = 0; j < o.height; ++j)
    for (int i = 0; i < o.width; ++i) {
      const double x = i + 0.5, y = j + 0.5;  // texel centre
      const double u = x / o.width, v = y / o.height;
      // Checker: soft XOR of two soft square waves (value 1 in even columns / rows of cells).
      auto wave = [soft](double t, double cell) {
        const int k = static_cast<int>(std::floor(t / cell));
        const double a = k * cell, b = a + cell;
        const double in = ramp(t, a, b, soft);  // 1 inside cell k, 0.5 on its ends
        return (k % 2 == 0) ? in : 1.0 - in;
      };
      const double cx = wave(x, cell), cy = wave(y, cell);
      const double light = cx + cy - 2 * cx * cy;  // 1 in light cells, 0 in dark ones
      const double shade = 0.5 + 0.5 * light;
      // Glyph marks: sum of the unit boxes around the texel (abutting boxes sum to 1), capped.
      const int ui = static_cast<int>(std::floor(x / unit)), uj = static_cast<int>(std::floor(y / unit));
      double mark = 0;
      for (int dj = -1; dj <= 1; ++dj)
        for (int di = -1; di <= 1; ++di)
          if (unitOn(o.seed, ui + di, uj + dj))
            mark += ramp(x, (ui + di) * unit, (ui + di + 1) * unit, soft) *
                    ramp(y, (uj + dj) * unit, (uj + dj + 1) * unit, soft);
      mark = std::min(1.0, mark);
      const double base[3] = {(0.30 + 0.60 * u) * shade, (0.30 + 0.55 * v) * shade, (0.90 - 0.60 * u) * shade};
      const double ink[3] = {0.10, 0.07, 0.16};
      uint16_t* p = img.pixel(i, j);
      for (int c = 0; c < 3; ++c) {
        const double s = base[c] * (1 - mark) + ink[c] * mark;  // sRGB
        p[c] = static_cast<uint16_t>(std::lround(srgbToLinear(static_cast<float>(s)) * 65535.0));
      }
      p[3] = 65535;
    }
  return img;
}

}  // namespace flexi
