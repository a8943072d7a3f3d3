#include "core/atlas/chart_packing.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <numeric>
#include <string>

#include "core/raster/triangle_raster.h"

namespace flexi {

namespace {

constexpr int kMaxSize = 16384;
constexpr int32_t kEmpty = INT32_MAX;

// A chart rotated into its packing orientation, translated so that its bounding box starts at 0.
struct Prepared {
  std::vector<Eigen::Vector2d> p;
  const Triangles* faces = nullptr;
  double ex = 0.0, ey = 0.0;  // bounding box extent
  double area = 0.0;
};

double cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Convex hull, counter-clockwise (Andrew's monotone chain).
std::vector<Eigen::Vector2d> convexHull(std::vector<Eigen::Vector2d> pts) {
  std::sort(pts.begin(), pts.end(), [](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  pts.erase(std::unique(pts.begin(), pts.end()), pts.end());
  if (pts.size() < 3) return pts;
  std::vector<Eigen::Vector2d> hull(2 * pts.size());
  size_t k = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    while (k >= 2 && cross(hull[k - 2], hull[k - 1], pts[i]) <= 0) --k;
    hull[k++] = pts[i];
  }
  for (size_t i = pts.size() - 1, t = k + 1; i > 0; --i) {
    while (k >= t && cross(hull[k - 2], hull[k - 1], pts[i - 1]) <= 0) --k;
    hull[k++] = pts[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

// The rotation (a proper one: no mirroring) taking the chart's minimum-area bounding rectangle to
// the axes with its long side along x.
Eigen::Matrix2d packingRotation(const std::vector<Eigen::Vector2d>& pts) {
  const std::vector<Eigen::Vector2d> hull = convexHull(pts);
  Eigen::Matrix2d best = Eigen::Matrix2d::Identity();
  if (hull.size() < 3) return best;
  double best_area = INFINITY;
  double best_w = 0.0, best_h = 0.0;
  for (size_t i = 0; i < hull.size(); ++i) {
    const Eigen::Vector2d e = hull[(i + 1) % hull.size()] - hull[i];
    const double len = e.norm();
    if (!(len > 0.0)) continue;
    const Eigen::Vector2d d = e / len, n(-d.y(), d.x());
    double lo_d = INFINITY, hi_d = -INFINITY, lo_n = INFINITY, hi_n = -INFINITY;
    for (const Eigen::Vector2d& q : hull) {
      lo_d = std::min(lo_d, q.dot(d));
      hi_d = std::max(hi_d, q.dot(d));
      lo_n = std::min(lo_n, q.dot(n));
      hi_n = std::max(hi_n, q.dot(n));
    }
    const double area = (hi_d - lo_d) * (hi_n - lo_n);
    if (area < best_area * (1.0 - 1e-9)) {
      best_area = area;
      best << d.x(), d.y(), -d.y(), d.x();  // maps d to +x, n to +y
      best_w = hi_d - lo_d;
      best_h = hi_n - lo_n;
    }
  }
  if (best_h > best_w) {
    Eigen::Matrix2d quarter;
    quarter << 0.0, 1.0, -1.0, 0.0;  // (x, y) -> (y, -x), determinant 1
    best = quarter * best;
  }
  return best;
}

int64_t floorDiv(int64_t a, int64_t b) {  // b > 0
  return a >= 0 ? a / b : -((-a + b - 1) / b);
}
int64_t ceilDiv(int64_t a, int64_t b) { return -floorDiv(-a, b); }

// For every column i of a w x h target, calls span(i, j0, j1) with the rows j0..j1 whose pixel
// centres lie in the closed triangle (a, b, c) after the rasterizer's snapping
// (core/raster/triangle_raster.h): a superset of what rasterizeTriangle produces (which may leave
// out centres exactly on an edge), computed per column instead of per pixel.
template <class Span>
void columnSpans(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c, int w, int h,
                 Span&& span) {
  constexpr int64_t S = kSubpixel;
  const int64_t X[3] = {snapToSubpixel(a.x()), snapToSubpixel(b.x()), snapToSubpixel(c.x())};
  const int64_t Y[3] = {snapToSubpixel(a.y()), snapToSubpixel(b.y()), snapToSubpixel(c.y())};
  const int64_t lo = std::min({X[0], X[1], X[2]}), hi = std::max({X[0], X[1], X[2]});
  const int i0 = std::max<int64_t>(0, ceilDiv(lo - S / 2, S)), i1 = std::min<int64_t>(w - 1, floorDiv(hi - S / 2, S));
  for (int i = i0; i <= i1; ++i) {
    const int64_t px = int64_t{i} * S + S / 2;
    // The triangle's vertical extent at px runs from the lowest to the highest point where an
    // edge reaches px; the rows whose centres j·S + S/2 lie in it follow edge by edge (ceil and
    // floor are monotone), exactly in integers: snapped frame coordinates stay below 2^22, so
    // |n| < 2^45.
    int64_t j0 = INT64_MAX, j1 = INT64_MIN;
    for (int k = 0; k < 3; ++k) {
      const int64_t x0 = X[k], y0 = Y[k], x1 = X[(k + 1) % 3], y1 = Y[(k + 1) % 3];
      if (px < std::min(x0, x1) || px > std::max(x0, x1)) continue;
      if (x0 == x1) {  // vertical edge: all of it
        j0 = std::min(j0, ceilDiv(std::min(y0, y1) - S / 2, S));
        j1 = std::max(j1, floorDiv(std::max(y0, y1) - S / 2, S));
        continue;
      }
      int64_t d = x1 - x0, n = y0 * d + (px - x0) * (y1 - y0);  // y = n / d
      if (d < 0) n = -n, d = -d;
      j0 = std::min(j0, ceilDiv(n - (S / 2) * d, S * d));
      j1 = std::max(j1, floorDiv(n - (S / 2) * d, S * d));
    }
    if (j0 == INT64_MAX) continue;
    j0 = std::max<int64_t>(j0, 0);
    j1 = std::min<int64_t>(j1, h - 1);
    if (j0 <= j1) span(i, static_cast<int>(j0), static_cast<int>(j1));
  }
}

// The texels a chart reserves at one scale, per column of its frame: the rows of the texels its
// faces cover (centres) or its vertices lie in, and the bottom of that set dilated by the gutter.
struct Footprint {
  int w = 0, h = 0;                     // frame size in texels
  std::vector<int32_t> top;             // per column: first reserved row, kEmpty if none
  std::vector<int32_t> bottom;          // per column: last reserved row, -1 if none
  std::vector<int32_t> dilated_bottom;  // per column: last row of the dilated footprint, -1 if none
  // The non-empty columns, highest-reaching first: the skyline usually stops a chart at its top,
  // so the search for its resting height gives up on a column early.
  std::vector<int32_t> columns;
  int min_col = 0, max_col = -1, min_row = 0, max_row = -1;
};

class Packer {
 public:
  Packer(std::vector<Prepared> charts, const ChartPackingOptions& options)
      : charts_(std::move(charts)), options_(options), W_(options.width), H_(options.height) {
    order_.resize(charts_.size());
    std::iota(order_.begin(), order_.end(), 0);
    std::stable_sort(order_.begin(), order_.end(), [&](int32_t a, int32_t b) {
      return charts_[a].ey > charts_[b].ey || (charts_[a].ey == charts_[b].ey && charts_[a].ex > charts_[b].ex);
    });
  }

  // Tries to place every chart at scale s with the given dilation; fills ox_, oy_, turn_.
  // Each chart is tried in its four quarter turns (with options.rotate) and takes the one whose
  // bottom comes to rest highest.
  bool place(double s, int dilation) {
    dilation_ = dilation;
    pad_ = dilation + 1;
    margin_ = (options_.gutter + 1) / 2;
    sky_.assign(static_cast<size_t>(W_), margin_);
    ox_.assign(charts_.size(), 0);
    oy_.assign(charts_.size(), 0);
    turn_.assign(charts_.size(), 0);
    const int turns = options_.rotate ? 4 : 1;
    Footprint fp, best_fp;
    for (int32_t c : order_) {
      int best_bottom = INT32_MAX, best_ox = 0, best_oy = 0, best_turn = -1;
      for (int t = 0; t < turns; ++t) {
        footprint(c, t, s, fp);
        int ox, oy;
        if (!restingPlace(c, t, s, fp, ox, oy)) continue;
        if (oy + fp.max_row < best_bottom) {
          best_bottom = oy + fp.max_row;
          best_ox = ox;
          best_oy = oy;
          best_turn = t;
          std::swap(fp, best_fp);
        }
      }
      if (best_turn < 0) return false;
      commit(c, best_turn, best_ox, best_oy, best_fp);
    }
    return true;
  }

  // Final texel-exact check of the placement from place(s, dilation): writes normalized
  // coordinates, returns false when a covered texel falls outside the footprint it was packed
  // with (rounding between the frame and the atlas), and lists self-overlapping charts.
  bool finish(double s, ChartPacking& out) {
    out.uv.assign(charts_.size(), TexCoords());
    out.scale = s;
    out.covered_texels = 0;
    out.self_overlapping.clear();
    Footprint fp;
    std::vector<uint8_t> seen;
    for (size_t c = 0; c < charts_.size(); ++c) {
      const Prepared& ch = charts_[c];
      TexCoords& uv = out.uv[c];
      uv.resize(static_cast<Eigen::Index>(ch.p.size()), 2);
      for (size_t v = 0; v < ch.p.size(); ++v) {
        const Eigen::Vector2d q = turned(ch, turn_[c], v);
        const double x = s * q.x() + pad_ + ox_[c], y = s * q.y() + pad_ + oy_[c];
        uv(static_cast<Eigen::Index>(v), 0) = std::clamp(x / W_, 0.0, 1.0);
        uv(static_cast<Eigen::Index>(v), 1) = std::clamp(y / H_, 0.0, 1.0);
      }
      footprint(static_cast<int32_t>(c), turn_[c], s, fp);
      seen.assign(static_cast<size_t>(fp.w) * fp.h, 0);
      bool inside = true, overlap = false;
      const Triangles& faces = *ch.faces;
      for (Eigen::Index f = 0; f < faces.rows(); ++f) {
        Eigen::Vector2d q[3];
        for (int k = 0; k < 3; ++k) q[k] = Eigen::Vector2d(uv(faces(f, k), 0) * W_, uv(faces(f, k), 1) * H_);
        rasterizeTriangle(q[0], q[1], q[2], W_, H_, [&](int i, int j, const Eigen::Vector3d&) {
          const int k = i - ox_[c], r = j - oy_[c];
          if (k < 0 || k >= fp.w || r < 0 || r >= fp.h || r < fp.top[k] || r > fp.bottom[k]) {
            inside = false;
            return;
          }
          uint8_t& cell = seen[static_cast<size_t>(r) * fp.w + k];
          if (cell)
            overlap = true;
          else
            ++out.covered_texels;
          cell = 1;
        });
      }
      if (!inside) return false;
      if (overlap) out.self_overlapping.push_back(static_cast<int32_t>(c));
    }
    return true;
  }

  double maxExtent() const {
    double e = 0.0;
    for (const Prepared& c : charts_) e = std::max({e, c.ex, c.ey});
    return e;
  }

 private:
  // Vertex v of a chart turned by t quarter turns counter-clockwise (on the image, y down: the
  // turns are proper rotations, no mirroring), its bounding box again starting at 0.
  static Eigen::Vector2d turned(const Prepared& ch, int t, size_t v) {
    const Eigen::Vector2d& p = ch.p[v];
    switch (t) {
      case 1:
        return {p.y(), ch.ex - p.x()};
      case 2:
        return {ch.ex - p.x(), ch.ey - p.y()};
      case 3:
        return {ch.ey - p.y(), p.x()};
      default:
        return p;
    }
  }
  static double extentX(const Prepared& ch, int t) { return t % 2 == 0 ? ch.ex : ch.ey; }
  static double extentY(const Prepared& ch, int t) { return t % 2 == 0 ? ch.ey : ch.ex; }

  void footprint(int32_t c, int t, double s, Footprint& fp) const {
    const Prepared& ch = charts_[c];
    fp.w = static_cast<int>(std::ceil(s * extentX(ch, t))) + 2 * pad_ + 1;
    fp.h = static_cast<int>(std::ceil(s * extentY(ch, t))) + 2 * pad_ + 1;
    fp.top.assign(static_cast<size_t>(fp.w), kEmpty);
    fp.bottom.assign(static_cast<size_t>(fp.w), -1);
    auto mark = [&](int i, int j) {
      fp.top[i] = std::min(fp.top[i], j);
      fp.bottom[i] = std::max(fp.bottom[i], j);
    };
    auto frame = [&](int32_t v) {
      const Eigen::Vector2d q = turned(ch, t, static_cast<size_t>(v));
      return Eigen::Vector2d(s * q.x() + pad_, s * q.y() + pad_);
    };
    const Triangles& faces = *ch.faces;
    for (Eigen::Index f = 0; f < faces.rows(); ++f)
      columnSpans(frame(faces(f, 0)), frame(faces(f, 1)), frame(faces(f, 2)), fp.w, fp.h, [&](int i, int j0, int j1) {
        fp.top[i] = std::min(fp.top[i], j0);
        fp.bottom[i] = std::max(fp.bottom[i], j1);
      });
    // A chart too small to cover any texel centre still reserves the texel of its first vertex,
    // so that it has texels of its own to be painted and sampled.
    if (std::all_of(fp.bottom.begin(), fp.bottom.end(), [](int32_t b) { return b < 0; })) {
      const Eigen::Vector2d q = frame(0);
      mark(std::clamp(static_cast<int>(std::floor(q.x())), 0, fp.w - 1),
           std::clamp(static_cast<int>(std::floor(q.y())), 0, fp.h - 1));
    }
    fp.min_col = fp.w;
    fp.max_col = -1;
    fp.min_row = INT32_MAX;
    fp.max_row = -1;
    for (int i = 0; i < fp.w; ++i) {
      if (fp.bottom[i] < 0) continue;
      fp.min_col = std::min(fp.min_col, i);
      fp.max_col = i;
      fp.min_row = std::min(fp.min_row, fp.top[i]);
      fp.max_row = std::max(fp.max_row, fp.bottom[i]);
    }
    fp.columns.clear();
    for (int i = fp.min_col; i <= fp.max_col; ++i)
      if (fp.bottom[i] >= 0) fp.columns.push_back(i);
    std::sort(fp.columns.begin(), fp.columns.end(),
              [&](int32_t x, int32_t y) { return fp.top[x] < fp.top[y] || (fp.top[x] == fp.top[y] && x < y); });
    // The dilation stays inside the frame: reserved texels are at least pad = dilation + 1 from
    // its sides (vertices lie in [pad, pad + extent]).
    fp.dilated_bottom.assign(static_cast<size_t>(fp.w), -1);
    for (int i = fp.min_col; i <= fp.max_col; ++i) {
      if (fp.bottom[i] < 0) continue;
      for (int d = std::max(0, i - dilation_); d <= std::min(fp.w - 1, i + dilation_); ++d)
        fp.dilated_bottom[d] = std::max(fp.dilated_bottom[d], fp.bottom[i] + dilation_);
    }
  }

  // Where chart c, turned by t, comes to rest on the skyline: the highest place, the leftmost
  // among equals. False when it does not fit.
  bool restingPlace(int32_t c, int t, double s, const Footprint& fp, int& best_ox_out, int& best_oy_out) const {
    const Prepared& ch = charts_[c];
    // Reserved texels inside [margin, size - margin), the geometry inside [0, size].
    const int ox_lo = std::max(margin_ - fp.min_col, -pad_);
    const int ox_hi =
        std::min(W_ - 1 - margin_ - fp.max_col, static_cast<int>(std::floor(W_ - pad_ - s * extentX(ch, t))));
    const int oy_lo = std::max(margin_ - fp.min_row, -pad_);
    const int oy_hi =
        std::min(H_ - 1 - margin_ - fp.max_row, static_cast<int>(std::floor(H_ - pad_ - s * extentY(ch, t))));
    if (ox_lo > ox_hi || oy_lo > oy_hi) return false;
    // The resting height at ox, or some value >= bound once it is known to reach bound.
    auto heightAt = [&](int ox, int bound) {
      int oy = oy_lo;
      for (size_t q = 0; q < fp.columns.size() && oy < bound; ++q) {
        const int k = fp.columns[q];
        oy = std::max(oy, sky_[ox + k] - fp.top[k]);
      }
      return oy;
    };
    const int limit = oy_hi + 1;
    int best_ox = INT32_MAX, best_oy = INT32_MAX;
    // A first guess, under the chart's highest-reaching column the lowest point of the skyline,
    // bounds the scan below from the start.
    {
      const int k = fp.columns.front();
      int x = ox_lo + k;
      for (int y = ox_lo + k; y <= ox_hi + k; ++y)
        if (sky_[y] < sky_[x]) x = y;
      const int guess = x - k;
      const int oy = heightAt(guess, limit);
      if (oy <= oy_hi) best_ox = guess, best_oy = oy;
    }
    // Bottom-left: the highest resting place, the leftmost among equals. (Preferring the place
    // with the least area between the chart and the skyline instead made no difference over the
    // benchmark meshes, within ±1% utilization.)
    for (int ox = ox_lo; ox <= ox_hi; ++ox) {
      if (best_oy == oy_lo && ox >= best_ox) break;  // nothing rests higher or further left
      const int bound = best_oy >= limit ? limit : (ox < best_ox ? best_oy + 1 : best_oy);
      const int oy = heightAt(ox, bound);
      if (oy < bound && (oy < best_oy || ox < best_ox)) best_ox = ox, best_oy = oy;
    }
    if (best_oy == INT32_MAX) return false;
    best_ox_out = best_ox;
    best_oy_out = best_oy;
    return true;
  }

  void commit(int32_t c, int t, int best_ox, int best_oy, const Footprint& fp) {
    ox_[c] = best_ox;
    oy_[c] = best_oy;
    turn_[c] = t;
    for (int k = 0; k < fp.w; ++k) {
      const int x = best_ox + k;
      if (fp.dilated_bottom[k] >= 0 && x >= 0 && x < W_)
        sky_[x] = std::max(sky_[x], best_oy + fp.dilated_bottom[k] + 1);
    }
  }

  std::vector<Prepared> charts_;
  const ChartPackingOptions& options_;
  const int W_, H_;
  std::vector<int32_t> order_;
  int dilation_ = 0, pad_ = 1, margin_ = 0;
  std::vector<int> sky_;
  std::vector<int> ox_, oy_, turn_;
};

}  // namespace

Expected<ChartPacking> packCharts(std::span<const PackingChart> charts, const ChartPackingOptions& options) {
  if (options.width < 1 || options.width > kMaxSize || options.height < 1 || options.height > kMaxSize)
    return invalidArgument("atlas size must be in [1, " + std::to_string(kMaxSize) + "], got " +
                           std::to_string(options.width) + " x " + std::to_string(options.height));
  if (options.gutter < 0 || options.gutter > 256)
    return invalidArgument("gutter must be in [0, 256], got " + std::to_string(options.gutter));
  if (!(options.scale_tolerance > 0.0 && options.scale_tolerance < 1.0))
    return invalidArgument("scale_tolerance must be in (0, 1)");
  const ProgressRange progress(&options.progress, 0.0f, 1.0f);

  std::vector<Prepared> prepared(charts.size());
  double total_area = 0.0;
  for (size_t c = 0; c < charts.size(); ++c) {
    const PackingChart& chart = charts[c];
    if (chart.faces.rows() == 0) return invalidArgument("chart " + std::to_string(c) + " has no faces");
    for (Eigen::Index f = 0; f < chart.faces.rows(); ++f)
      for (int k = 0; k < 3; ++k)
        if (chart.faces(f, k) < 0 || chart.faces(f, k) >= chart.uv.rows())
          return invalidArgument("chart " + std::to_string(c) + " face " + std::to_string(f) + " has a bad index");
    if (!chart.uv.allFinite()) return invalidArgument("chart " + std::to_string(c) + " has non-finite coordinates");
    Prepared& p = prepared[c];
    p.faces = &chart.faces;
    p.p.resize(static_cast<size_t>(chart.uv.rows()));
    for (Eigen::Index v = 0; v < chart.uv.rows(); ++v) p.p[v] = chart.uv.row(v).transpose();
    const Eigen::Matrix2d rotation = options.rotate ? packingRotation(p.p) : Eigen::Matrix2d::Identity();
    Eigen::Vector2d lo(INFINITY, INFINITY), hi(-INFINITY, -INFINITY);
    for (Eigen::Vector2d& q : p.p) {
      q = rotation * q;
      lo = lo.cwiseMin(q);
      hi = hi.cwiseMax(q);
    }
    for (Eigen::Vector2d& q : p.p) q -= lo;
    p.ex = hi.x() - lo.x();
    p.ey = hi.y() - lo.y();
    for (Eigen::Index f = 0; f < chart.faces.rows(); ++f)
      p.area += 0.5 * std::abs(cross(p.p[chart.faces(f, 0)], p.p[chart.faces(f, 1)], p.p[chart.faces(f, 2)]));
    total_area += p.area;
  }
  ChartPacking out;
  if (charts.empty()) return out;

  Packer packer(std::move(prepared), options);
  const double extent = packer.maxExtent();
  if (!(extent > 0.0)) return invalidArgument("every chart has zero extent");
  // Upper bound: the charts' area fills the atlas exactly. Without any area, the scale that
  // makes the largest chart span the atlas.
  double s_fit = total_area > 0.0 ? std::sqrt(double(options.width) * options.height / total_area)
                                  : std::min(options.width, options.height) / extent;
  s_fit = std::min(s_fit, 2.0 * std::max(options.width, options.height) / extent);
  // Below this scale every chart is about one texel: smaller does not free any room.
  const double s_min = 0.25 / extent;
  int trials = 0;
  auto report = [&]() { return progress.check(std::min(0.95f, static_cast<float>(++trials) / 14.0f)); };

  for (int safety = 0; safety < 3; ++safety) {
    const int dilation = options.gutter + safety;
    double lo = 0.0, hi = s_fit * 1.02;
    for (double s = hi; s >= s_min; s *= 0.85) {
      const bool ok = packer.place(s, dilation);
      FLEXI_RETURN_IF_ERROR(report());
      if (ok) {
        lo = s;
        break;
      }
      hi = s;
    }
    if (lo == 0.0)
      return resourceExhausted(std::to_string(charts.size()) + " charts with a gutter of " +
                               std::to_string(options.gutter) + " texels do not fit in a " +
                               std::to_string(options.width) + " x " + std::to_string(options.height) +
                               " atlas; use a larger atlas or a smaller gutter");
    while (hi > lo * (1.0 + options.scale_tolerance)) {
      const double mid = std::sqrt(lo * hi);
      const bool ok = packer.place(mid, dilation);
      FLEXI_RETURN_IF_ERROR(report());
      (ok ? lo : hi) = mid;
    }
    FLEXI_ASSERT(packer.place(lo, dilation), "a scale that packed no longer packs");
    if (packer.finish(lo, out)) {
      FLEXI_RETURN_IF_ERROR(progress.check(1.0f));
      return out;
    }
  }
  FLEXI_ASSERT(false, "packed charts keep covering texels outside their footprints");
  return out;
}

}  // namespace flexi
