#include "core/synthetic/procedural_texture.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

#include "core/synthetic/text_raster.h"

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

namespace {

// Coverage of a polygon (even-odd fill) with an anti-aliased edge `soft` texels wide, max-combined.
void drawPolygon(CoverageMask& mask, const std::vector<Eigen::Vector2d>& poly, double soft) {
  if (poly.size() < 3) return;
  Eigen::Vector2d lo = poly[0], hi = poly[0];
  for (const Eigen::Vector2d& p : poly) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  const int i0 = std::max(0, static_cast<int>(std::floor(lo.x() - soft)));
  const int i1 = std::min(mask.width - 1, static_cast<int>(std::ceil(hi.x() + soft)));
  const int j0 = std::max(0, static_cast<int>(std::floor(lo.y() - soft)));
  const int j1 = std::min(mask.height - 1, static_cast<int>(std::ceil(hi.y() + soft)));
  for (int j = j0; j <= j1; ++j)
    for (int i = i0; i <= i1; ++i) {
      const Eigen::Vector2d p(i + 0.5, j + 0.5);
      double d = std::numeric_limits<double>::infinity();
      bool inside = false;
      for (size_t k = 0, n = poly.size(); k < n; ++k) {
        const Eigen::Vector2d& a = poly[k];
        const Eigen::Vector2d& b = poly[(k + 1) % n];
        const Eigen::Vector2d ab = b - a;
        const double t = std::clamp((p - a).dot(ab) / std::max(1e-12, ab.squaredNorm()), 0.0, 1.0);
        d = std::min(d, (p - (a + t * ab)).norm());
        if ((a.y() > p.y()) != (b.y() > p.y()) && p.x() < a.x() + (p.y() - a.y()) / (b.y() - a.y()) * ab.x())
          inside = !inside;
      }
      const float c = static_cast<float>(std::clamp(0.5 + (inside ? d : -d) / soft, 0.0, 1.0));
      float& dst = mask.alpha[static_cast<size_t>(j) * mask.width + i];
      dst = std::max(dst, c);
    }
}

// Axis-aligned rectangle [x0, x1] x [y0, y1] with ramps on its edges.
void drawRect(CoverageMask& mask, double x0, double y0, double x1, double y1, double soft) {
  drawPolygon(mask, {{x0, y0}, {x1, y0}, {x1, y1}, {x0, y1}}, soft);
}

struct Rgb {
  double r, g, b;
};
constexpr Rgb srgb(int r, int g, int b) { return {r / 255.0, g / 255.0, b / 255.0}; }

}  // namespace

LinearImage makeMugTexture(const MugTextureOptions& o) {
  LinearImage img;
  if (o.width < 1 || o.height < 1) return img;
  const int W = o.width, H = o.height;
  const double soft = std::max(1e-6, o.softness);
  const double x0 = o.print_u0 * W, x1 = o.print_u1 * W, y0 = o.print_v0 * H, y1 = o.print_v1 * H;
  const double bw = x1 - x0, bh = y1 - y0;  // the print in texels
  const double cx = o.text_center_u * W;

  // The print's texels (with room for the edge ramps) on a canvas in sRGB; every layer is drawn into
  // one reused mask in canvas coordinates and blended onto the canvas by its coverage.
  const Rgb teal = srgb(0, 122, 135), glaze = srgb(250, 248, 241), pale = srgb(196, 226, 228), navy = srgb(24, 34, 82),
            coral = srgb(232, 86, 64), gold = srgb(250, 196, 60), flap = srgb(246, 168, 150);
  const int ox = std::clamp(static_cast<int>(std::floor(std::min(x0, x1) - 2 * soft)), 0, W);
  const int oy = std::clamp(static_cast<int>(std::floor(std::min(y0, y1) - 2 * soft)), 0, H);
  const int cw = std::clamp(static_cast<int>(std::ceil(std::max(x0, x1) + 2 * soft)), 0, W) - ox;
  const int ch = std::clamp(static_cast<int>(std::ceil(std::max(y0, y1) + 2 * soft)), 0, H) - oy;
  std::vector<Rgb> canvas(static_cast<size_t>(std::max(0, cw)) * std::max(0, ch), teal);
  CoverageMask mask(std::max(0, cw), std::max(0, ch));
  const Eigen::Vector2d o2(ox, oy);
  // Draws one layer: `draw` fills the (cleared) mask given the canvas offset, then it is blended.
  auto layer = [&](Rgb c, auto&& draw) {
    std::fill(mask.alpha.begin(), mask.alpha.end(), 0.0f);
    draw(mask);
    for (size_t k = 0; k < canvas.size(); ++k) {
      const double a = mask.alpha[k];
      canvas[k] = {canvas[k].r + a * (c.r - canvas[k].r), canvas[k].g + a * (c.g - canvas[k].g),
                   canvas[k].b + a * (c.b - canvas[k].b)};
    }
  };
  auto polygon = [&](std::vector<Eigen::Vector2d> poly) {
    for (Eigen::Vector2d& p : poly) p -= o2;
    return [poly = std::move(poly), soft](CoverageMask& m) { drawPolygon(m, poly, soft); };
  };
  auto rects = [&](std::vector<Eigen::Vector4d> rs) {
    return [rs = std::move(rs), soft, o2](CoverageMask& m) {
      for (const Eigen::Vector4d& r : rs) drawRect(m, r[0] - o2.x(), r[1] - o2.y(), r[2] - o2.x(), r[3] - o2.y(), soft);
    };
  };

  // The print's ends run a few texels past u0 and u1, so it closes at the seam without an edge ramp.
  const double xl = x0 - 4 * soft, xr = x1 + 4 * soft;
  layer(glaze, rects({{xl, y0, xr, y1}}));
  if (bw > 0 && bh > 0) {
    // Pale dots on a triangular lattice between the stripes, all around the mug.
    const double pitch = 0.085 * bh;
    const int cols = std::max(1, static_cast<int>(std::lround(bw / pitch)));
    const double px = bw / cols;  // a whole number of dots around, so the pattern closes at the seam
    layer(pale, [&](CoverageMask& m) {
      for (int r = 0;; ++r) {
        const double y = y0 + 0.19 * bh + r * 0.866 * pitch;
        if (y > y0 + 0.81 * bh) break;
        for (int c = 0; c < cols; ++c)
          drawDisc(m, Eigen::Vector2d(x0 + (c + 0.25 + 0.5 * (r % 2)) * px, y) - o2, 0.16 * pitch, soft);
      }
    });
    // Stripes along the rim and the base: a wide band and a thin line each.
    layer(teal, rects({{xl, y0, xr, y0 + 0.075 * bh},
                       {xl, y0 + 0.105 * bh, xr, y0 + 0.125 * bh},
                       {xl, y1 - 0.125 * bh, xr, y1 - 0.105 * bh},
                       {xl, y1 - 0.075 * bh, xr, y1}}));
    // Logo: a sticker (a square with its top-right corner peeled over) carrying a star.
    const double s = 0.2 * bh, ly = y0 + 0.3 * bh, c = 0.32 * s;  // side, centre height, peeled corner
    const double l = cx - 0.5 * s, t = ly - 0.5 * s, r = cx + 0.5 * s, b = ly + 0.5 * s;
    layer(coral, polygon({{l, t}, {r - c, t}, {r, t + c}, {r, b}, {l, b}}));
    layer(flap, polygon({{r - c, t}, {r - c, t + c}, {r, t + c}}));
    std::vector<Eigen::Vector2d> star;
    for (int k = 0; k < 10; ++k) {
      const double a = -std::numbers::pi / 2 + k * std::numbers::pi / 5, rad = (k % 2 ? 0.16 : 0.38) * s;
      star.emplace_back(cx + rad * std::cos(a), ly + 0.04 * s + rad * std::sin(a));
    }
    layer(gold, polygon(star));
    // The two lines of text, centred.
    TextStyle big;
    big.cap_height = o.line1_cap * bh;
    big.stroke_width = 0.17;
    big.tracking = 0.1;
    big.softness = soft;
    TextStyle small = big;
    small.cap_height = o.line2_cap * bh;
    small.stroke_width = 0.15;
    small.tracking = 0.14;
    layer(navy, [&](CoverageMask& m) {
      drawText(m, o.line1, cx - 0.5 * textWidth(o.line1, big) - ox, y0 + 0.63 * bh - oy, big);
    });
    layer(coral, [&](CoverageMask& m) {
      drawText(m, o.line2, cx - 0.5 * textWidth(o.line2, small) - ox, y0 + 0.76 * bh - oy, small);
    });
  }

  img.width = W;
  img.height = H;
  img.rgba.resize(static_cast<size_t>(W) * H * 4);
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i) {
      const bool on_canvas = i >= ox && i < ox + cw && j >= oy && j < oy + ch;
      const Rgb col = on_canvas ? canvas[static_cast<size_t>(j - oy) * cw + (i - ox)] : teal;
      uint16_t* p = img.pixel(i, j);
      const double rgb[3] = {col.r, col.g, col.b};
      for (int k = 0; k < 3; ++k)
        p[k] = static_cast<uint16_t>(std::lround(srgbToLinear(static_cast<float>(rgb[k])) * 65535.0));
      p[3] = 65535;
    }
  return img;
}

}  // namespace flexi
