#include "core/synthetic/text_raster.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace flexi {

namespace {

// Builds one glyph's skeleton in font units (cap height 10, y up).
struct Glyph {
  std::vector<StrokeSegment> segments;
  double width = 0;  // advance without tracking

  void L(double x0, double y0, double x1, double y1) { segments.push_back({{x0, y0}, {x1, y1}}); }
  // Elliptic arc from angle a0 to a1 (degrees, counter-clockwise from +x; a1 < a0 runs clockwise),
  // a segment every ~10 degrees.
  void A(double cx, double cy, double rx, double ry, double a0, double a1) {
    const int n = std::max(2, static_cast<int>(std::ceil(std::abs(a1 - a0) / 10.0)));
    Eigen::Vector2d prev;
    for (int k = 0; k <= n; ++k) {
      const double a = (a0 + (a1 - a0) * k / n) * std::numbers::pi / 180.0;
      const Eigen::Vector2d p(cx + rx * std::cos(a), cy + ry * std::sin(a));
      if (k > 0) segments.push_back({prev, p});
      prev = p;
    }
  }
  void dot(double x, double y) { L(x, y - 0.15, x, y + 0.15); }
};

// Lower-case bowls: the ellipse the round letters (a b d g o p q) share.
void bowl(Glyph& g, double cx) { g.A(cx, 3.25, 3.0, 3.25, 0, 360); }

// The glyph table: one glyph a line or a few, kept compact so the letters can be read as a table.
// clang-format off
Glyph makeGlyph(char c) {
  Glyph g;
  switch (c) {
    case ' ': g.width = 3.5; break;
    // Capitals: 10 high.
    case 'A': g.width = 7; g.L(0, 0, 3.5, 10); g.L(3.5, 10, 7, 0); g.L(1.3, 3.6, 5.7, 3.6); break;
    case 'B':
      g.width = 6.5;
      g.L(0, 0, 0, 10); g.L(0, 10, 3.8, 10); g.A(3.8, 7.6, 2.4, 2.4, 90, -90); g.L(3.8, 5.2, 0, 5.2);
      g.L(3.8, 5.2, 4.1, 5.2); g.A(4.1, 2.6, 2.6, 2.6, 90, -90); g.L(4.1, 0, 0, 0);
      break;
    case 'C': g.width = 7.5; g.A(4.2, 5, 4.2, 5, 42, 318); break;
    case 'D': g.width = 7.5; g.L(0, 0, 0, 10); g.L(0, 10, 2.7, 10); g.A(2.7, 5, 4.8, 5, 90, -90); g.L(2.7, 0, 0, 0); break;
    case 'E': g.width = 6; g.L(6, 10, 0, 10); g.L(0, 10, 0, 0); g.L(0, 0, 6, 0); g.L(0, 5.2, 5, 5.2); break;
    case 'F': g.width = 6; g.L(6, 10, 0, 10); g.L(0, 10, 0, 0); g.L(0, 5.2, 5, 5.2); break;
    case 'G': g.width = 8; g.A(4.2, 5, 4.2, 5, 42, 360); g.L(8.4, 5, 8.4, 1.8); g.L(8.4, 4.6, 5, 4.6); break;
    case 'H': g.width = 7; g.L(0, 0, 0, 10); g.L(7, 0, 7, 10); g.L(0, 5.2, 7, 5.2); break;
    case 'I': g.width = 0; g.L(0, 0, 0, 10); break;
    case 'J': g.width = 5.5; g.L(5.5, 10, 5.5, 3); g.A(2.75, 3, 2.75, 3, 0, -165); break;
    case 'K': g.width = 6.5; g.L(0, 0, 0, 10); g.L(6.5, 10, 0, 3.5); g.L(2.3, 5.6, 6.8, 0); break;
    case 'L': g.width = 5.5; g.L(0, 10, 0, 0); g.L(0, 0, 5.5, 0); break;
    case 'M': g.width = 9; g.L(0, 0, 0, 10); g.L(0, 10, 4.5, 1.5); g.L(4.5, 1.5, 9, 10); g.L(9, 10, 9, 0); break;
    case 'N': g.width = 7; g.L(0, 0, 0, 10); g.L(0, 10, 7, 0); g.L(7, 0, 7, 10); break;
    case 'O': g.width = 8.4; g.A(4.2, 5, 4.2, 5, 0, 360); break;
    case 'P': g.width = 6.5; g.L(0, 0, 0, 10); g.L(0, 10, 3.7, 10); g.A(3.7, 7.2, 2.8, 2.8, 90, -90); g.L(3.7, 4.4, 0, 4.4); break;
    case 'Q': g.width = 8.4; g.A(4.2, 5, 4.2, 5, 0, 360); g.L(5.2, 2.4, 8.6, -0.6); break;
    case 'R':
      g.width = 6.8;
      g.L(0, 0, 0, 10); g.L(0, 10, 3.7, 10); g.A(3.7, 7.2, 2.8, 2.8, 90, -90); g.L(3.7, 4.4, 0, 4.4);
      g.L(3.4, 4.4, 6.8, 0);
      break;
    case 'S': g.width = 6.6; g.A(3.3, 7.45, 3.1, 2.55, 25, 270); g.A(3.3, 2.45, 3.3, 2.45, 90, -155); break;
    case 'T': g.width = 7; g.L(0, 10, 7, 10); g.L(3.5, 10, 3.5, 0); break;
    case 'U': g.width = 7; g.L(0, 10, 0, 3.5); g.A(3.5, 3.5, 3.5, 3.5, 180, 360); g.L(7, 3.5, 7, 10); break;
    case 'V': g.width = 7.5; g.L(0, 10, 3.75, 0); g.L(3.75, 0, 7.5, 10); break;
    case 'W': g.width = 10.5; g.L(0, 10, 2.6, 0); g.L(2.6, 0, 5.25, 8); g.L(5.25, 8, 7.9, 0); g.L(7.9, 0, 10.5, 10); break;
    case 'X': g.width = 7; g.L(0, 10, 7, 0); g.L(0, 0, 7, 10); break;
    case 'Y': g.width = 7; g.L(0, 10, 3.5, 5); g.L(7, 10, 3.5, 5); g.L(3.5, 5, 3.5, 0); break;
    case 'Z': g.width = 7; g.L(0, 10, 7, 10); g.L(7, 10, 0, 0); g.L(0, 0, 7, 0); break;
    // Lower case: x-height 6.5, ascenders 10, descenders -3.5.
    case 'a': g.width = 6; bowl(g, 3); g.L(6, 6.5, 6, 0); break;
    case 'b': g.width = 6; g.L(0, 10, 0, 0); bowl(g, 3); break;
    case 'c': g.width = 5.8; g.A(3.1, 3.25, 3.1, 3.25, 45, 315); break;
    case 'd': g.width = 6; g.L(6, 10, 6, 0); bowl(g, 3); break;
    case 'e': g.width = 6.2; g.L(0.1, 3.4, 6.2, 3.4); g.A(3.15, 3.25, 3.05, 3.25, 0, 315); break;
    case 'f': g.width = 4.5; g.L(1.6, 0, 1.6, 8); g.A(3.4, 8, 1.8, 2, 180, 30); g.L(0, 6.3, 4.2, 6.3); break;
    case 'g': g.width = 6; bowl(g, 3); g.L(6, 6.5, 6, -1); g.A(3, -1, 3, 2.5, 0, -160); break;
    case 'h': g.width = 6; g.L(0, 10, 0, 0); g.A(3, 3.5, 3, 3, 180, 0); g.L(6, 3.5, 6, 0); break;
    case 'i': g.width = 0; g.L(0, 0, 0, 6.5); g.dot(0, 9.0); break;
    case 'j': g.width = 3; g.L(3, 6.5, 3, -1.2); g.A(0.8, -1.2, 2.2, 2.3, 0, -160); g.dot(3, 9.0); break;
    case 'k': g.width = 5.6; g.L(0, 10, 0, 0); g.L(5.4, 6.5, 0, 2.4); g.L(2.1, 3.9, 5.8, 0); break;
    case 'l': g.width = 0; g.L(0, 10, 0, 0); break;
    case 'm':
      g.width = 10;
      g.L(0, 6.5, 0, 0); g.A(2.5, 4, 2.5, 2.5, 180, 0); g.L(5, 4, 5, 0); g.A(7.5, 4, 2.5, 2.5, 180, 0);
      g.L(10, 4, 10, 0);
      break;
    case 'n': g.width = 6; g.L(0, 6.5, 0, 0); g.A(3, 3.5, 3, 3, 180, 0); g.L(6, 3.5, 6, 0); break;
    case 'o': g.width = 6.4; g.A(3.2, 3.25, 3.2, 3.25, 0, 360); break;
    case 'p': g.width = 6; g.L(0, 6.5, 0, -3.5); bowl(g, 3); break;
    case 'q': g.width = 6; g.L(6, 6.5, 6, -3.5); bowl(g, 3); break;
    case 'r': g.width = 4.4; g.L(0, 6.5, 0, 0); g.A(3.6, 3.3, 3.6, 3.1, 180, 75); break;
    case 's': g.width = 5.4; g.A(2.7, 4.9, 2.5, 1.6, 25, 270); g.A(2.7, 1.65, 2.7, 1.65, 90, -155); break;
    case 't': g.width = 4.2; g.L(1.6, 9, 1.6, 1.6); g.A(3.4, 1.6, 1.8, 1.6, 180, 300); g.L(0, 6.3, 4.2, 6.3); break;
    case 'u': g.width = 6; g.L(0, 6.5, 0, 3); g.A(3, 3, 3, 3, 180, 360); g.L(6, 6.5, 6, 0); break;
    case 'v': g.width = 6; g.L(0, 6.5, 3, 0); g.L(3, 0, 6, 6.5); break;
    case 'w': g.width = 9; g.L(0, 6.5, 2.2, 0); g.L(2.2, 0, 4.5, 5.2); g.L(4.5, 5.2, 6.8, 0); g.L(6.8, 0, 9, 6.5); break;
    case 'x': g.width = 6; g.L(0, 6.5, 6, 0); g.L(0, 0, 6, 6.5); break;
    case 'y': g.width = 6; g.L(0, 6.5, 3.1, 0); g.L(6, 6.5, 1.4, -3.5); break;
    case 'z': g.width = 5.8; g.L(0, 6.5, 5.8, 6.5); g.L(5.8, 6.5, 0, 0); g.L(0, 0, 5.8, 0); break;
    // Digits: 10 high.
    case '0': g.width = 6.4; g.A(3.2, 5, 3.2, 5, 0, 360); break;
    case '1': g.width = 4; g.L(0.5, 7.8, 3, 10); g.L(3, 10, 3, 0); break;
    case '2': g.width = 6.2; g.A(3.1, 7, 3, 3, 160, -35); g.L(5.56, 5.28, 0, 0); g.L(0, 0, 6.2, 0); break;
    case '3': g.width = 6.2; g.A(3, 7.55, 2.8, 2.45, 150, -90); g.A(3, 2.55, 3.1, 2.55, 90, -150); break;
    case '4': g.width = 6.6; g.L(4.6, 0, 4.6, 10); g.L(4.6, 10, 0, 3); g.L(0, 3, 6.6, 3); break;
    case '5': g.width = 6.2; g.L(5.6, 10, 0.8, 10); g.L(0.8, 10, 0.4, 5.6); g.A(3.1, 3.2, 3.1, 3.2, 135, -150); break;
    case '6':
      g.width = 6.2; g.A(3.4, 5, 3.1, 5, 75, 180); g.L(0.3, 5, 0.3, 3); g.A(3.1, 3.1, 2.8, 3.1, 180, 540); break;
    case '7': g.width = 6.2; g.L(0, 10, 6.2, 10); g.L(6.2, 10, 2, 0); break;
    case '8': g.width = 6.2; g.A(3.1, 7.5, 2.6, 2.5, 0, 360); g.A(3.1, 2.5, 3.1, 2.5, 0, 360); break;
    case '9':
      g.width = 6.2; g.A(3.1, 6.9, 2.8, 3.1, 0, 360); g.L(5.9, 6.9, 5.9, 5); g.A(2.8, 5, 3.1, 5, 0, -105); break;
    // Punctuation.
    case '.': g.width = 0; g.dot(0, 0.2); break;
    case ',': g.width = 1; g.L(1, 0.4, 0, -2); break;
    case ':': g.width = 0; g.dot(0, 0.2); g.dot(0, 5.8); break;
    case ';': g.width = 1; g.dot(1, 5.8); g.L(1, 0.4, 0, -2); break;
    case '!': g.width = 0; g.L(0, 10, 0, 3.2); g.dot(0, 0.2); break;
    case '?': g.width = 5.6; g.A(2.8, 7.4, 2.8, 2.6, 160, -60); g.L(4.2, 5.15, 2.8, 3.6); g.L(2.8, 3.6, 2.8, 3); g.dot(2.8, 0.2); break;
    case '\'': g.width = 0; g.L(0, 10, 0, 7.4); break;
    case '"': g.width = 2.2; g.L(0, 10, 0, 7.4); g.L(2.2, 10, 2.2, 7.4); break;
    case '-': g.width = 4; g.L(0, 4, 4, 4); break;
    case '+': g.width = 6; g.L(0, 4.5, 6, 4.5); g.L(3, 1.5, 3, 7.5); break;
    case '*': g.width = 5; g.L(2.5, 9.5, 2.5, 4.5); g.L(0.3, 8.25, 4.7, 5.75); g.L(0.3, 5.75, 4.7, 8.25); break;
    case '/': g.width = 5; g.L(0, -1, 5, 10.5); break;
    case '(': g.width = 2.5; g.A(5.5, 4.5, 5.5, 6.5, 130, 230); break;
    case ')': g.width = 2.5; g.A(-3, 4.5, 5.5, 6.5, 50, -50); break;
    case '&':
      g.width = 7.5;
      g.L(7.5, 0, 1.4, 6.8); g.A(3.2, 8.1, 1.9, 1.9, 215, -35); g.L(4.75, 7.0, 1.0, 3.4);
      g.A(3.1, 2.6, 3.0, 2.6, 160, 300); g.L(4.6, 0.35, 7.2, 3.6);
      break;
    default:  // no glyph: a hollow box
      g.width = 6; g.L(0, 0, 6, 0); g.L(6, 0, 6, 10); g.L(6, 10, 0, 10); g.L(0, 10, 0, 0); break;
  }
  return g;
}
// clang-format on

// Coverage of a texel centre at distance d from a shape's edge-defining skeleton of half width h.
float edgeCoverage(double d, double h, double soft) {
  return static_cast<float>(std::clamp((h - d) / soft + 0.5, 0.0, 1.0));
}

double segmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (p - (a + t * ab)).norm();
}

}  // namespace

double CoverageMask::sum(int x0, int y0, int x1, int y1) const {
  double s = 0;
  for (int j = std::max(0, y0); j < std::min(height, y1); ++j)
    for (int i = std::max(0, x0); i < std::min(width, x1); ++i) s += at(i, j);
  return s;
}

std::vector<StrokeSegment> layoutText(std::string_view text, double tracking, double* advance) {
  std::vector<StrokeSegment> out;
  double x = 0;
  bool first = true;
  for (char c : text) {
    const Glyph g = makeGlyph(c);
    if (!first) x += tracking;
    first = false;
    for (const StrokeSegment& s : g.segments) out.push_back({s.a + Eigen::Vector2d(x, 0), s.b + Eigen::Vector2d(x, 0)});
    x += g.width;
  }
  if (advance) *advance = x;
  return out;
}

double textWidth(std::string_view text, const TextStyle& style) {
  double advance = 0;
  layoutText(text, 10.0 * (style.tracking + style.stroke_width), &advance);
  return advance * style.cap_height / 10.0;
}

void drawStroke(CoverageMask& mask, const Eigen::Vector2d& a, const Eigen::Vector2d& b, double width, double softness) {
  const double h = 0.5 * width, soft = std::max(1e-6, softness), reach = h + soft;
  const int i0 = std::max(0, static_cast<int>(std::floor(std::min(a.x(), b.x()) - reach)));
  const int i1 = std::min(mask.width - 1, static_cast<int>(std::ceil(std::max(a.x(), b.x()) + reach)));
  const int j0 = std::max(0, static_cast<int>(std::floor(std::min(a.y(), b.y()) - reach)));
  const int j1 = std::min(mask.height - 1, static_cast<int>(std::ceil(std::max(a.y(), b.y()) + reach)));
  for (int j = j0; j <= j1; ++j)
    for (int i = i0; i <= i1; ++i) {
      const float c = edgeCoverage(segmentDistance(Eigen::Vector2d(i + 0.5, j + 0.5), a, b), h, soft);
      float& dst = mask.alpha[static_cast<size_t>(j) * mask.width + i];
      dst = std::max(dst, c);
    }
}

void drawDisc(CoverageMask& mask, const Eigen::Vector2d& centre, double radius, double softness) {
  drawStroke(mask, centre, centre, 2.0 * radius, softness);
}

void drawText(CoverageMask& mask, std::string_view text, double x, double y, const TextStyle& style) {
  const double scale = style.cap_height / 10.0;  // texels per font unit
  for (const StrokeSegment& s : layoutText(text, 10.0 * (style.tracking + style.stroke_width))) {
    const Eigen::Vector2d a(x + s.a.x() * scale, y - s.a.y() * scale), b(x + s.b.x() * scale, y - s.b.y() * scale);
    drawStroke(mask, a, b, style.stroke_width * style.cap_height, style.softness);
  }
}

}  // namespace flexi
