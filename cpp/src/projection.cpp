#include "handtrack/projection.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <numeric>
#include <string>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "handtrack/error.hpp"

namespace handtrack {
namespace {

// The points whose hull is an outline, structure of arrays (the hull reads
// x and y only; depth and cap tag travel with the index).
struct HullInput {
  std::array<double, kMaxOutlineVertices> x, y, depth;
  std::array<int8_t, kMaxOutlineVertices> cap;
  bool less(int i, int j) const { return x[i] < x[j] || (x[i] == x[j] && y[i] < y[j]); }
  double cross(int o, int a, int b) const {
    return (x[a] - x[o]) * (y[b] - y[o]) - (y[a] - y[o]) * (x[b] - x[o]);
  }
};

double cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Indices first..first+n-1 form a convex polygon in cyclic order (either
// orientation); writes them to `out` sorted by (x, y) in linear time: the
// two chains from the leftmost to the rightmost vertex are each x-monotone,
// so they merge. A projected cap circle is such a polygon (perspective maps
// a planar convex polygon in front of the camera to a convex polygon and
// keeps the order).
void sorted_from_cycle(const HullInput& h, int first, int n, uint8_t* out) {
  int lo = first, hi = first;
  for (int i = first + 1; i < first + n; ++i) {
    if (h.less(i, lo)) lo = i;
    if (h.less(hi, i)) hi = i;
  }
  const int last = first + n - 1;
  int f = lo == last ? first : lo + 1, b = lo == first ? last : lo - 1, k = 0;
  int nf = (hi - lo + n) % n, nb = n - 1 - nf;  // steps left on each chain (hi on forward)
  out[k++] = uint8_t(lo);
  while (nf > 0 || nb > 0) {
    if (nb == 0 || (nf > 0 && !h.less(b, f))) {
      out[k++] = uint8_t(f);
      f = f == last ? first : f + 1;
      --nf;
    } else {
      out[k++] = uint8_t(b);
      b = b == first ? last : b - 1;
      --nb;
    }
  }
}

// Insertion sort by (x, y): linear on input that is already (nearly) sorted,
// which keeps the order exact even where a degenerate, edge-on cap breaks a
// chain's monotonicity by rounding.
void insertion_sort(const HullInput& h, uint8_t* idx, int n) {
  for (int i = 1; i < n; ++i) {
    if (!h.less(idx[i], idx[i - 1])) continue;
    const uint8_t p = idx[i];
    int j = i;
    for (; j > 0 && h.less(p, idx[j - 1]); --j) idx[j] = idx[j - 1];
    idx[j] = p;
  }
}

// The outline's vertices idx[0..n) (counter-clockwise) with their depth,
// cap tag, edge lengths, bounding box, perimeter and farthest depth.
void write_outline(const HullInput& h, const uint8_t* idx, int n, Outline& out) {
  out.size = n;
  double x_min = std::numeric_limits<double>::infinity(), y_min = x_min;
  double x_max = -x_min, y_max = -x_min, perimeter = 0, z_max = 0;
  for (int i = 0; i < n; ++i) {
    const int p = idx[i], q = idx[i + 1 == n ? 0 : i + 1];
    const double x = h.x[p], y = h.y[p];
    out.px[i] = Eigen::Vector2d(x, y);
    out.depth_mm[i] = h.depth[p];
    out.cap[i] = h.cap[p];
    z_max = std::max(z_max, h.depth[p]);
    x_min = std::min(x_min, x);
    x_max = std::max(x_max, x);
    y_min = std::min(y_min, y);
    y_max = std::max(y_max, y);
    const double dx = h.x[q] - x, dy = h.y[q] - y;
    out.edge_px[i] = std::sqrt(dx * dx + dy * dy);
    perimeter += out.edge_px[i];
  }
  out.z_max_mm = z_max;
  out.x_min = x_min;
  out.x_max = x_max;
  out.y_min = y_min;
  out.y_max = y_max;
  out.perimeter_px = perimeter;
}

// Andrew's monotone chain on points already sorted by (x, y). Written here
// (not cv::convexHull) because we must carry each vertex's depth and cap tag
// along, and it runs on <= 128 points with no allocation. Used for the palm
// slab and as the fallback of frustum_outline.
void convex_hull_sorted(const HullInput& h, const uint8_t* idx, int n, Outline& out) {
  // Exact arithmetic keeps <= n + 1 entries; sized for 2n so that inconsistent
  // rounding can never write past the end (a NaN cross now pops: !(c > 0)).
  std::array<uint8_t, 2 * kMaxOutlineVertices> hull;
  int k = 0;
  for (int i = 0; i < n; ++i) {  // lower chain
    const int p = idx[i];
    while (k >= 2 && !(h.cross(hull[k - 2], hull[k - 1], p) > 0)) --k;
    hull[k++] = uint8_t(p);
  }
  for (int i = n - 2, lower = k + 1; i >= 0; --i) {  // upper chain
    const int p = idx[i];
    while (k >= lower && !(h.cross(hull[k - 2], hull[k - 1], p) > 0)) --k;
    hull[k++] = uint8_t(p);
  }
  write_outline(h, hull.data(), std::clamp(k - 1, 0, kMaxOutlineVertices), out);
}

// Pixel coordinates, depth and cap tag of camera-frame point p as hull input i.
inline void put(HullInput& h, int i, const Eigen::Vector3d& p, int8_t cap, const Camera& cam) {
  const double iz = 1.0 / p.z();
  h.x[i] = cam.fx * p.x() * iz + cam.cx;
  h.y[i] = cam.fy * p.y() * iz + cam.cy;
  h.depth[i] = p.z();
  h.cap[i] = cap;
}

// The outline of a frustum built directly, without a hull. A frustum is
// convex, so a point of a cap's rim is on its outline exactly where one of
// the two faces meeting there (the cap disc, the lateral surface) faces the
// camera and the other does not. Around the axis u, in the basis (e1, e2) of
// the cap circles, the lateral surface at angle phi has the outward normal
// w(phi) - k u (w = cos phi e1 + sin phi e2, k = (rb - ra) / length), and it
// faces the camera (at the origin) where
//     g(phi) = n . p = A cos phi + B sin phi + C < 0,
//     A = e1 . a, B = e2 . a, C = ra - k u . a,
// the same along the whole generator line at phi. g = 0 at the two lateral
// tangent points T+ (g falling through 0) and T-, the ends of the two
// generators that bound the outline. So each cap contributes one arc of its
// rim between T+ and T- (the side where g < 0 if the cap faces away from the
// camera, g > 0 if it faces it), sampled at the cap polygon's angles strictly
// inside the arc, and the outline is: cap a's arc, the generator at its end,
// cap b's arc, the other generator. That is about half the points of the
// hull of both cap polygons, no sort or merge, and exact tangent points.
//
// e1 is perpendicular to the axis and to the viewing ray of the axis'
// midpoint, so A = 0 up to rounding, B = -|u x mid| < 0, and the arcs lie
// around the angles pi/2 (g < 0) and 3 pi/2 (g > 0): each is scanned from the
// cap polygon angle at or after the other one's centre, which keeps its
// points in increasing angle. Returns false where this cannot decide (a cap
// near edge-on, the axis nearly along the viewing ray with both rims whole,
// A not negligible) and the caller takes the general hull.
bool frustum_outline(const Solid& s, const Eigen::Vector3d& u, double length,
                     const Eigen::Vector3d& e1, const Eigen::Vector3d& e2, int m,
                     const double* cos_m, const double* sin_m,
                     const std::array<double, 2>& cos_view, const Camera& cam, HullInput& h,
                     Outline& out) {
  // A cap seen nearly edge-on projects to a sliver whose arc points are
  // collinear to rounding: the general hull sorts that out.
  if (!(std::abs(cos_view[0]) >= 1e-3) || !(std::abs(cos_view[1]) >= 1e-3)) return false;
  const double k = (s.rb - s.ra) / length;
  const double A = e1.dot(s.a), B = e2.dot(s.a), C = s.ra - k * u.dot(s.a);
  const double R = std::sqrt(A * A + B * B);
  if (!(R > 1e-9 * s.a.norm()) || !(std::abs(A) <= 1e-9 * R)) return false;
  // Whether each cap's arc is where the lateral surface faces the camera
  // (g < 0): where the cap disc itself faces away (outward normals -u at a, u at b).
  const std::array<bool, 2> arc_front = {!(u.dot(s.a) > 0), !(u.dot(s.b) < 0)};
  int n = 0;
  auto rim = [&](int cap, double c, double sn) {  // the rim point at angle (cos, sin)
    const Eigen::Vector3d& centre = cap ? s.b : s.a;
    const double r = cap ? s.rb : s.ra;
    put(h, n++, centre + (c * r) * e1 + (sn * r) * e2, int8_t(cap), cam);
  };
  std::array<double, kMaxOutlineVertices / 2> g;
  int behind = 0, facing = 0;  // polygon angles where the lateral surface faces away / the camera
  for (int i = 0; i < m; ++i) {
    g[i] = A * cos_m[i] + B * sin_m[i] + C;
    facing += g[i] < 0;
    behind += g[i] > 0;
  }
  // Two arcs of up to m points and four tangent points must fit.
  if ((arc_front[0] ? facing : behind) + (arc_front[1] ? facing : behind) + 4 > kMaxOutlineVertices)
    return false;
  if (!(R > std::abs(C) * (1 + 1e-12))) {
    // No tangent points (the axis close to the viewing ray): the lateral
    // surface faces the camera everywhere (C < 0) or nowhere, and the outline
    // is the one rim that lies wholly on it.
    const bool lateral_front = C < 0;
    if (arc_front[0] == lateral_front && arc_front[1] == lateral_front) return false;
    const int whole = arc_front[0] == lateral_front ? 0 : arc_front[1] == lateral_front ? 1 : -1;
    if (whole < 0) return false;
    for (int i = 0; i < m; ++i) rim(whole, cos_m[i], sin_m[i]);
  } else {
    // T+- at psi +- delta, (cos psi, sin psi) = (A, B) / R, cos delta = -C / R.
    const double cp = A / R, sp = B / R, cd = -C / R, sd = std::sqrt(1 - cd * cd);
    const std::array<double, 2> t_plus = {cp * cd - sp * sd, sp * cd + cp * sd};
    const std::array<double, 2> t_minus = {cp * cd + sp * sd, sp * cd - cp * sd};
    // Table angles within this much of a tangent point are left to it.
    const double margin = 1e-9 * R;
    // One cap's arc: its start tangent, the polygon angles inside, its end
    // tangent (a front arc runs T+ -> T-, a back arc T- -> T+), reversed on request.
    auto arc = [&](int cap, bool reverse) {
      const bool front = arc_front[cap];
      const auto& first = front ? t_plus : t_minus;
      const auto& last = front ? t_minus : t_plus;
      const auto& t0 = reverse ? last : first;
      const auto& t1 = reverse ? first : last;
      rim(cap, t0[0], t0[1]);
      // The scan starts at the polygon angle at or after 3 pi/2 (front arcs)
      // or pi/2 (back arcs), the centre of the other arc; both < m for m >= 4.
      const int start = front ? (3 * m + 3) / 4 : (m + 3) / 4;
      const int from = n;
      for (int j = 0; j < m; ++j) {
        const int i = start + j < m ? start + j : start + j - m;
        if (front ? g[i] < -margin : g[i] > margin) rim(cap, cos_m[i], sin_m[i]);
      }
      if (reverse) {
        std::reverse(h.x.begin() + from, h.x.begin() + n);
        std::reverse(h.y.begin() + from, h.y.begin() + n);
        std::reverse(h.depth.begin() + from, h.depth.begin() + n);
      }
      rim(cap, t1[0], t1[1]);
    };
    // Cap b's arc starts where cap a's ends unless both are front arcs (neither
    // cap faces the camera; both cannot): then it is walked backwards.
    const bool both_front = arc_front[0] && arc_front[1];
    arc(0, false);
    arc(1, both_front);
  }
  // Counter-clockwise (positive shoelace area in pixel coordinates), from the
  // (x, y)-smallest vertex, as the general hull gives it.
  double area2 = 0;
  int first = 0;
  for (int i = 0, j = n - 1; i < n; j = i++) {
    area2 += h.x[j] * h.y[i] - h.x[i] * h.y[j];
    if (h.less(i, first)) first = i;
  }
  if (!(area2 > 0) && !(area2 < 0)) return false;
  std::array<uint8_t, kMaxOutlineVertices> idx;
  const int dir = area2 > 0 ? 1 : -1;
  for (int i = 0, v = first; i < n; ++i) {
    idx[i] = uint8_t(v);
    v = dir == 1 ? (v + 1 == n ? 0 : v + 1) : (v == 0 ? n - 1 : v - 1);
  }
  write_outline(h, idx.data(), n, out);
  return true;
}

// floor and ceil of a value already clamped to a modest range (|v| < 2^30):
// truncation plus a correction, without the libm call or the rounding-mode
// dance std::floor/std::ceil cost on baseline x86-64 (no SSE4.1 roundsd).
inline int floor_int(double v) {
  const int i = int(v);
  return i - (v < double(i));
}
inline int ceil_int(double v) {
  const int i = int(v);
  return i + (v > double(i));
}

// The least multiple of step (>= 1) that is >= v (v >= 0). A power of two
// (every shipped configuration's step) skips the integer division: this runs
// once per outline edge, and the divisions were ~8 % of the silhouette's time.
inline int round_up(int v, int step) {
  if ((step & (step - 1)) == 0) return (v + step - 1) & -step;
  return (v + step - 1) / step * step;
}

// Whether a ray enters a solid before a depth (Solid::entry_depth < limit),
// with everything that depends on the solid alone hoisted out: the occlusion
// test casts ~100 rays per evaluation at a few solids, and per ray only the
// terms in `dir` remain. The slab: solid.cpp's six face half-spaces. The
// frustum: solid.cpp's lateral quadric, but tested over the interval of t
// between the cap planes instead of solved for its roots.
struct RayTarget {
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  bool slab = false, empty = false;
  // Frustum: axis u, length L, radius(h) = ra + k h; w0, au, r0, C as in solid.cpp.
  Eigen::Vector3d u, w0;
  double length = 0, k = 0, au = 0, r0 = 0, C = 0;
  // Slab: outward face normals n and n.p0.
  std::array<Eigen::Vector3d, 6> n;
  std::array<double, 6> np;

  void prepare(const Solid& s) {
    slab = s.kind == Solid::Kind::kSlab;
    if (slab) {
      const auto& c = s.corners;
      Eigen::Vector3d centre = Eigen::Vector3d::Zero();
      for (const auto& p : c) centre += p;
      centre /= 8.0;
      int f = 0;
      auto face = [&](const Eigen::Vector3d& p0, const Eigen::Vector3d& p1,
                      const Eigen::Vector3d& p2) {
        Eigen::Vector3d nn = (p1 - p0).cross(p2 - p0);
        if (nn.dot(centre - p0) > 0) nn = -nn;
        n[f] = nn;
        np[f++] = nn.dot(p0);
      };
      face(c[0], c[1], c[2]);
      face(c[4], c[5], c[6]);
      for (int i = 0; i < 4; ++i) face(c[i], c[(i + 1) % 4], c[4 + i]);
      return;
    }
    const Eigen::Vector3d axis = s.b - s.a;
    length = axis.norm();
    empty = !(length > 0);
    if (empty) return;
    u = axis / length;
    k = (s.rb - s.ra) / length;
    au = -s.a.dot(u);
    w0 = -s.a + s.a.dot(u) * u;
    r0 = s.ra + k * au;
    C = w0.squaredNorm() - r0 * r0;
  }

  // Whether the ray along `dir` enters the solid before depth `limit`: the
  // entry depth of solid.cpp < limit. The slab stops at the first face that
  // decides.
  bool hides(const Eigen::Vector3d& dir, double limit) const {
    if (slab) {
      double t_in = 0, t_out = kInf;
      for (int f = 0; f < 6; ++f) {
        const double nd = n[f].dot(dir);
        if (std::abs(nd) < 1e-15) {
          if (-np[f] > 0) return false;  // outside a face it runs parallel to
          continue;
        }
        const double t = np[f] / nd;
        if (nd > 0)
          t_out = std::min(t_out, t);
        else
          t_in = std::max(t_in, t);
        if (!(t_in < limit) || t_out < t_in) return false;  // t_in only grows, t_out only falls
      }
      return t_in > 0;
    }
    if (empty) return false;
    // The ray is inside the frustum at some t in (0, limit): the slab between
    // the cap planes, 0 <= h(t) <= L, bounds t to an interval, and over it the
    // lateral quadric f(t) = A t^2 + B t + C (<= 0 inside the cone; within the
    // slab the radius is positive, so it is the frustum's nappe) must reach 0.
    // The caps are the interval's ends. No roots: a square root and the two
    // cap tests fewer than solid.cpp's entry depth, which
    // tests/cpp/test_occlusion.cpp holds this test to.
    const double du = dir.dot(u);
    double lo = 0, hi = limit;
    if (std::abs(du) > 1e-12) {
      const double ta = -au / du, tb = (length - au) / du;  // the ray at the cap planes
      lo = std::max(lo, std::min(ta, tb));
      hi = std::min(hi, std::max(ta, tb));
    } else if (!(au >= 0 && au <= length)) {
      return false;  // parallel to the caps and outside the slab
    }
    if (!(lo < hi)) return false;
    const Eigen::Vector3d wd = dir - du * u;
    const double r1 = k * du;
    const double A = wd.squaredNorm() - r1 * r1;
    const double B = 2 * (wd.dot(w0) - r0 * r1);
    const bool at_ends = ((A * lo + B) * lo + C <= 0) | ((A * hi + B) * hi + C <= 0);
    // A convex f's minimum C - B^2 / 4A at t = -B / 2A, when that lies within [lo, hi].
    const bool between = (A > 0) & (2 * A * lo <= -B) & (-B <= 2 * A * hi) & (B * B >= 4 * A * C);
    return at_ends | between;
  }
};

// The solids that may hide the edge samples of one outline, structure of
// arrays: per sample, one mask says which of them to test (box with the 1 px
// margin, and nearer somewhere), two at a time and without a branch per
// comparison (those branches were the hottest lines of compute_edge_samples
// under perf).
struct CandidateSet {
  static constexpr int kSlots = kNumSolids + 1;  // room for the pair's padding
  alignas(16) std::array<double, kSlots> x_lo, x_hi, y_lo, y_hi, z_min;
  std::array<int, kSlots> solid;
  int size = 0;

  void add(const Outline& q, int sj) {
    x_lo[size] = q.x_min - 1;
    x_hi[size] = q.x_max + 1;
    y_lo[size] = q.y_min - 1;
    y_hi[size] = q.y_max + 1;
    z_min[size] = q.z_min_mm;
    solid[size++] = sj;
    // The slot after the last is read as the pair's second half: never inside.
    x_lo[size] = y_lo[size] = std::numeric_limits<double>::infinity();
    x_hi[size] = y_hi[size] = z_min[size] = -std::numeric_limits<double>::infinity();
  }

  // Bit c set: p is in candidate c's box (the comparisons of `!(x < lo) &&
  // !(x > hi)`, so as the scalar test did) and the candidate is nearer than
  // hide_depth somewhere, or c's bit is in `joint` (tested by outline instead).
  uint32_t mask(double x, double y, double hide_depth, uint32_t joint) const {
    uint32_t in_box = 0, nearer = 0;
#if defined(__SSE2__)
    const __m128d vx = _mm_set1_pd(x), vy = _mm_set1_pd(y), vz = _mm_set1_pd(hide_depth);
    for (int c = 0; c < size; c += 2) {
      const __m128d out = _mm_or_pd(_mm_or_pd(_mm_cmplt_pd(vx, _mm_load_pd(&x_lo[c])),
                                              _mm_cmpgt_pd(vx, _mm_load_pd(&x_hi[c]))),
                                    _mm_or_pd(_mm_cmplt_pd(vy, _mm_load_pd(&y_lo[c])),
                                              _mm_cmpgt_pd(vy, _mm_load_pd(&y_hi[c]))));
      in_box |= uint32_t(~_mm_movemask_pd(out) & 3) << c;
      nearer |= uint32_t(_mm_movemask_pd(_mm_cmplt_pd(_mm_load_pd(&z_min[c]), vz))) << c;
    }
#else
    for (int c = 0; c < size; ++c) {
      in_box |= uint32_t(!(x < x_lo[c]) & !(x > x_hi[c]) & !(y < y_lo[c]) & !(y > y_hi[c])) << c;
      nearer |= uint32_t(z_min[c] < hide_depth) << c;
    }
#endif
    return in_box & (nearer | joint);
  }

  // Bit c set: candidate c's box overlaps [x0, x1] x [y0, y1] (the
  // comparisons of `!(lo > x1) && !(hi < x0)`) and its nearest depth is not
  // at or beyond z_limit, or c's bit is in `always`.
  uint32_t overlapping(double x0, double x1, double y0, double y1, double z_limit,
                       uint32_t always) const {
    uint32_t apart = 0, farther = 0;
#if defined(__SSE2__)
    const __m128d vx0 = _mm_set1_pd(x0), vx1 = _mm_set1_pd(x1), vy0 = _mm_set1_pd(y0),
                  vy1 = _mm_set1_pd(y1), vz = _mm_set1_pd(z_limit);
    for (int c = 0; c < size; c += 2) {
      const __m128d out = _mm_or_pd(_mm_or_pd(_mm_cmpgt_pd(_mm_load_pd(&x_lo[c]), vx1),
                                              _mm_cmplt_pd(_mm_load_pd(&x_hi[c]), vx0)),
                                    _mm_or_pd(_mm_cmpgt_pd(_mm_load_pd(&y_lo[c]), vy1),
                                              _mm_cmplt_pd(_mm_load_pd(&y_hi[c]), vy0)));
      apart |= uint32_t(_mm_movemask_pd(out)) << c;
      farther |= uint32_t(_mm_movemask_pd(_mm_cmpge_pd(_mm_load_pd(&z_min[c]), vz))) << c;
    }
#else
    for (int c = 0; c < size; ++c) {
      apart |= uint32_t((x_lo[c] > x1) | (x_hi[c] < x0) | (y_lo[c] > y1) | (y_hi[c] < y0)) << c;
      farther |= uint32_t(z_min[c] >= z_limit) << c;
    }
#endif
    return ~apart & ~(farther & ~always) & ((1u << size) - 1);
  }
};

// Per solid, the solids it shares a joint with (bits by solid index).
const std::array<uint32_t, kNumSolids>& joint_neighbours() {
  static const std::array<uint32_t, kNumSolids> bits = [] {
    const auto& parent = HandModel::solid_parent();
    std::array<uint32_t, kNumSolids> b{};
    for (int s = 0; s < kNumSolids; ++s)
      if (parent[size_t(s)] >= 0) {
        b[size_t(s)] |= 1u << parent[size_t(s)];
        b[size_t(parent[size_t(s)])] |= 1u << s;
      }
    return b;
  }();
  return bits;
}

// Strictly inside a counter-clockwise convex polygon.
// The definition: p is left of every edge (cross > 0). Every edge is tested,
// without a branch per edge: a sample at a joint lies near the outline across
// it, and where it leaves the loop was a coin toss for the branch predictor.
bool inside_every_edge(const Outline& o, const Eigen::Vector2d& p) {
  bool outside = false;
  for (int i = 0, j = o.size - 1; i < o.size; j = i++) outside |= cross(o.px[j], o.px[i], p) <= 0;
  return !outside;
}

// The same answer; above kScanVertices vertices in O(log n) crosses (the
// tangent-point outlines of the default caps have 8-14, and there the scan of
// every edge is faster): the two edges at vertex 0, a binary search for the
// wedge (v0, v_lo, v_lo+1) of the fan from vertex 0 that holds p, then that
// wedge's outer edge. Every edge cross it takes is the
// definition's own expression; where p lies within kMargin of a fan diagonal
// or of the outer edge (then rounding could put it on either side of an edge
// this test skips, at v_lo or v_lo+1), the definition decides.
bool inside(const Outline& o, double x, double y) {
  if (x <= o.x_min || x >= o.x_max || y <= o.y_min || y >= o.y_max) return false;
  const Eigen::Vector2d p(x, y);
  const int n = o.size;
  constexpr double kMargin = 1e-6;  // px²; crosses of in-image points carry ~1e-11 of rounding
  constexpr int kScanVertices = 16;
  if (n <= kScanVertices) return inside_every_edge(o, p);
  if (cross(o.px[0], o.px[1], p) <= 0 || cross(o.px[n - 1], o.px[0], p) <= 0) return false;
  int lo = 1, hi = n - 1;  // p is left of v0 -> v_lo and not left of v0 -> v_hi
  double d_lo = kMargin, d_hi = -kMargin;
  while (hi - lo > 1) {
    const int mid = (lo + hi) / 2;
    const double d = cross(o.px[0], o.px[mid], p);
    if (d > 0) {
      lo = mid;
      d_lo = d;
    } else {
      hi = mid;
      d_hi = d;
    }
  }
  const double e = cross(o.px[lo], o.px[hi], p);
  if (e <= 0) return false;
  if (d_lo < kMargin || d_hi > -kMargin || e < kMargin) return inside_every_edge(o, p);
  return true;
}

// Nominal outline length of a solid at rest, for sharing K among solids.
std::array<double, kNumSolids> nominal_perimeters(const HandShape& s) {
  std::array<double, kNumSolids> p{};
  const Eigen::Vector2d w(0.5 * s.wrist_width_mm, 0);
  const Eigen::Vector2d i(s.base_mm(1, 0) + s.radius_mm(3, 0), s.base_mm(1, 1));
  const Eigen::Vector2d k(s.base_mm(4, 0) - s.radius_mm(12, 0), s.base_mm(4, 1));
  p[kPalmSolid] = (i - w).norm() + (k - i).norm() + (k + w).norm() + 2 * w.norm();
  for (int d = 0; d < kNumDigits; ++d)
    for (int b = 0; b < kBonesPerDigit; ++b) {
      const int si = phalanx_solid(d, b);
      // Two lateral sides; the caps at joints are mostly hidden, the tip is not.
      p[si] = 2 * s.length_mm(d, b) + (b == 2 ? M_PI * s.radius_mm(si - 1, 1) : 0.0);
    }
  return p;
}

}  // namespace

void ProjectionConfig::validate() const {
  require(num_samples >= 4 * kNumSolids && num_samples <= 100000, "num_samples",
          "an integer in [" + std::to_string(4 * kNumSolids) + ", 100000]",
          std::to_string(num_samples));
  require(circle_points >= 4 && circle_points <= kMaxOutlineVertices / 2, "circle_points",
          "an integer in [4, 64]", std::to_string(circle_points));
  require(std::isfinite(circle_tolerance_px) && circle_tolerance_px >= 0, "circle_tolerance_px",
          "a non-negative distance in pixels (0: always circle_points)",
          std::to_string(circle_tolerance_px));
  require(std::isfinite(near_mm) && near_mm > 0, "near_mm", "a positive distance",
          std::to_string(near_mm));
  require(std::isfinite(occlusion_tolerance_mm) && occlusion_tolerance_mm >= 0,
          "occlusion_tolerance_mm", "a non-negative distance",
          std::to_string(occlusion_tolerance_mm));
  require_row_step(silhouette_row_step, "silhouette_row_step");
}

Projector::Projector(const HandModel& model, const Camera& camera, const ProjectionConfig& config)
    : model_(model), camera_(camera), config_(config) {
  camera_.validate();
  config_.validate();
  id_ = new_instance_id();
  // Largest-remainder share of K, at least 4 per solid.
  const auto perim = nominal_perimeters(model_.shape());
  const double total = std::accumulate(perim.begin(), perim.end(), 0.0);
  const int spare = config_.num_samples - 4 * kNumSolids;
  std::array<double, kNumSolids> remainder{};
  int given = 0;
  for (int s = 0; s < kNumSolids; ++s) {
    const double share = spare * perim[s] / total;
    samples_per_solid_[s] = 4 + int(share);
    remainder[s] = share - int(share);
    given += samples_per_solid_[s];
  }
  std::array<int, kNumSolids> order;
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return remainder[a] > remainder[b]; });
  for (int i = 0; given < config_.num_samples; ++i, ++given) ++samples_per_solid_[order[i]];

  for (int m = 4; m <= config_.circle_points; ++m) {
    circle_offset_[m] = int(cos_.size());
    sagitta_[m] = 1.0 - std::cos(M_PI / m);
    for (int i = 0; i < m; ++i) {
      cos_.push_back(std::cos(2 * M_PI * i / m));
      sin_.push_back(std::sin(2 * M_PI * i / m));
    }
  }
}

int Projector::cap_points(const Solid& s) const {
  const int most = config_.circle_points;
  const double tol = config_.circle_tolerance_px;
  if (!(tol > 0)) return most;
  // A bound on the image radius of the larger-looking cap: the circle lies in
  // its bounding sphere, whose image is at most f r d / (z (z - r)) across
  // (d = distance, z = depth of the centre; d / z is the off-axis stretch).
  // A cap reaching the near plane drops the solid anyway.
  auto radius_px = [&](const Eigen::Vector3d& c, double r) {
    const double z = std::max(c.z() - r, config_.near_mm);
    return r * c.norm() / (z * std::max(c.z(), z));
  };
  const double r_px =
      std::max(camera_.fx, camera_.fy) * std::max(radius_px(s.a, s.ra), radius_px(s.b, s.rb));
  for (int m = 4; m < most; m += 4)
    if (r_px * sagitta_[m] <= tol) return m;
  return most;
}

void Projector::project(const double* state, ProjectedHand& out) const {
  model_.forward(state, out.pose);
  compute_outlines(out);
  compute_edge_samples(out);
  compute_silhouette(out);
}

void Projector::compute_outlines(ProjectedHand& out) const {
  // Frustums: the outline built directly from the lateral tangent points and
  // the cap arcs between them (frustum_outline). The palm slab, and frustums
  // where that declines or config.general_hull asks for it: the general
  // convex hull of the corners or of the two cap polygons.
  HullInput h;
  std::array<std::array<uint8_t, kMaxOutlineVertices / 2>, 2> caps;
  std::array<uint8_t, kMaxOutlineVertices> order;
  for (int si = 0; si < kNumSolids; ++si) {
    const Solid& s = out.pose.solids[si];
    Outline& o = out.outlines[si];
    double z_min = std::numeric_limits<double>::infinity();
    int n = 0;
    out.reused[si] = out.recording[si] = false;
    if (config_.reuse_solids) {
      // Bitwise, so that a reused solid is exactly the one computed again.
      std::array<double, 24> key{};
      if (s.kind == Solid::Kind::kSlab) {
        for (int c = 0; c < 8; ++c)
          for (int i = 0; i < 3; ++i) key[size_t(3 * c + i)] = s.corners[size_t(c)][i];
      } else {
        key = {s.a.x(), s.a.y(), s.a.z(), s.b.x(), s.b.y(), s.b.z(), s.ra, s.rb};
      }
      SolidCache& sc = out.cache[si];
      if (sc.projector_id == id_ && std::memcmp(sc.key.data(), key.data(), sizeof key) == 0) {
        if (sc.has_points && sc.has_rows) {
          out.reused[si] = true;  // outlines[si] is still this solid's
          continue;
        }
        // The second call in a row with this solid: record it this time. Not
        // the first: where a solid moves at every call nothing repeats, and
        // recording would only cost.
        out.recording[si] = true;
      } else {
        sc.projector_id = id_;
        sc.key = key;
      }
      sc.has_points = sc.has_rows = false;
    }
    if (s.kind == Solid::Kind::kSlab) {
      for (const auto& c : s.corners) z_min = std::min(z_min, c.z());
      if (z_min >= config_.near_mm) {
        for (const auto& c : s.corners) {
          put(h, n, c, -1, camera_);
          order[n] = uint8_t(n);
          ++n;
        }
        insertion_sort(h, order.data(), n);
      }
    } else {
      // u = axis / |axis|, as Eigen's normalized() computes it, keeping the length.
      const Eigen::Vector3d axis = s.b - s.a;
      const double length = axis.norm();
      const Eigen::Vector3d u = length > 0 ? Eigen::Vector3d(axis / length) : axis;
      const Eigen::Vector3d mid = 0.5 * (s.a + s.b);
      // e1 perpendicular to the axis and to the viewing ray of the midpoint
      // (frustum_outline relies on it); e2 completes the cap circles' basis.
      Eigen::Vector3d e1 = u.cross(mid);
      if (e1.squaredNorm() < 1e-18) e1 = u.unitOrthogonal();
      e1.normalize();
      const Eigen::Vector3d e2 = u.cross(e1);
      // The nearest point of the solid is on a cap rim: c.z - r |(e1.z, e2.z)|.
      const double rim_z = std::sqrt(e1.z() * e1.z() + e2.z() * e2.z());
      z_min = std::min(s.a.z() - s.ra * rim_z, s.b.z() - s.rb * rim_z);
      if (z_min >= config_.near_mm) {
        const int m = cap_points(s);
        const double* cos_m = cos_.data() + circle_offset_[m];
        const double* sin_m = sin_.data() + circle_offset_[m];
        const std::array<double, 2> cos_view = {u.dot(s.a) / s.a.norm(), u.dot(s.b) / s.b.norm()};
        if (!config_.general_hull &&
            frustum_outline(s, u, length, e1, e2, m, cos_m, sin_m, cos_view, camera_, h, o)) {
          o.z_min_mm = z_min;
          continue;
        }
        // The general hull of the two cap polygons: each sorted by (x, y) in
        // linear time and the two merged, the monotone chain's input.
        for (int cap = 0; cap < 2; ++cap) {
          const Eigen::Vector3d& c = cap ? s.b : s.a;
          const double r = cap ? s.rb : s.ra;
          const Eigen::Vector3d r1 = r * e1, r2 = r * e2;
          for (int i = 0; i < m; ++i)
            put(h, cap * m + i, c + cos_m[i] * r1 + sin_m[i] * r2, int8_t(cap), camera_);
        }
        sorted_from_cycle(h, 0, m, caps[0].data());
        sorted_from_cycle(h, m, m, caps[1].data());
        std::merge(caps[0].begin(), caps[0].begin() + m, caps[1].begin(), caps[1].begin() + m,
                   order.begin(), [&h](int i, int j) { return h.less(i, j); });
        n = 2 * m;
        insertion_sort(h, order.data(), n);
      }
    }
    if (z_min < config_.near_mm) {
      o.size = 0;
      continue;
    }
    convex_hull_sorted(h, order.data(), n, o);
    o.z_min_mm = z_min;
  }
}

void Projector::compute_edge_samples(ProjectedHand& out) const {
  const auto& parent = HandModel::solid_parent();
  out.samples.resize(config_.num_samples);
  int k = 0, visible = 0;
  // Ray-cast targets, prepared on first use (most solids never occlude).
  std::array<RayTarget, kNumSolids> targets;
  std::array<bool, kNumSolids> prepared{};
  const double inv_fx = 1.0 / camera_.fx, inv_fy = 1.0 / camera_.fy;
  // Every projected solid's box and nearest depth, slot = solid index.
  CandidateSet solids;
  uint32_t projected = 0;
  for (int sj = 0; sj < kNumSolids; ++sj) {
    solids.add(out.outlines[sj], sj);
    projected |= uint32_t(out.outlines[sj].size >= 3) << sj;
  }
  for (int si = 0; si < kNumSolids; ++si) {
    const Outline& o = out.outlines[si];
    const int n = samples_per_solid_[si];
    // Solids that may cover part of this outline: bounding boxes overlap
    // (1 px margin) and some part is nearer than this solid's farthest point
    // (any part, for a solid sharing a joint with it). Their boxes and
    // nearest depths side by side, for the per-sample mask.
    CandidateSet cs;
    const int child = (si != kPalmSolid && (si - 1) % kBonesPerDigit < 2) ? si + 1 : -1;
    uint32_t parent_bit = 0, child_bit = 0;  // the joint neighbours' bits in the mask
    if (o.size >= 3) {
      const uint32_t near = solids.overlapping(o.x_min, o.x_max, o.y_min, o.y_max,
                                               o.z_max_mm - config_.occlusion_tolerance_mm,
                                               joint_neighbours()[size_t(si)]);
      for (uint32_t m = near & projected & ~(1u << si); m; m &= m - 1) {
        const int sj = __builtin_ctz(m);
        if (sj == parent[si]) parent_bit = 1u << cs.size;
        if (sj == child) child_bit = 1u << cs.size;
        cs.add(out.outlines[sj], sj);
      }
    }
    if (o.size < 3 || o.perimeter_px <= 0) {
      for (int j = 0; j < n; ++j, ++k)
        out.samples[k] = EdgeSample{0, 0, 0, 0, 0, int16_t(si), false};
      continue;
    }
    SolidCache& sc = out.cache[si];
    const bool reused = out.reused[si];
    const bool record = out.recording[si];
    if (record) {
      sc.points.resize(size_t(n));
      sc.samples.resize(size_t(n));
    }
    const double step = o.perimeter_px / n;
    int edge = 0;
    // The current edge's end, unit direction and cap tag change only when
    // the walk moves on to the next edge.
    double edge_start = 0, edge_len = o.edge_px[0];
    int e1 = 1;
    Eigen::Vector2d d(1, 0);  // set by enter_edge before any use
    int8_t cap = 0;
    auto enter_edge = [&] {
      e1 = edge + 1 == o.size ? 0 : edge + 1;
      d = edge_len > 0 ? Eigen::Vector2d((o.px[e1] - o.px[edge]) / edge_len)
                       : Eigen::Vector2d(1, 0);
      cap = o.cap[edge] == o.cap[e1] ? o.cap[edge] : int8_t(-1);
    };
    if (!reused) enter_edge();
    for (int j = 0; j < n; ++j, ++k) {
      OutlinePoint pt;
      EdgeSample& es = out.samples[k];
      if (reused) {
        pt = sc.points[size_t(j)];
        es = sc.samples[size_t(j)];
      } else {
        const double s = (j + 0.5) * step;
        if (s > edge_start + edge_len && edge < o.size - 1) {
          do {
            edge_start += edge_len;
            ++edge;
            edge_len = o.edge_px[edge];
          } while (s > edge_start + edge_len && edge < o.size - 1);
          enter_edge();
        }
        const double t = edge_len > 0 ? std::clamp((s - edge_start) / edge_len, 0.0, 1.0) : 0.0;
        pt.px = (1 - t) * o.px[edge] + t * o.px[e1];
        pt.depth_mm = (1 - t) * o.depth_mm[edge] + t * o.depth_mm[e1];
        pt.cap = cap;
        es.x_px = float(pt.px.x());
        es.y_px = float(pt.px.y());
        es.nx = float(d.y());  // outward normal of a counter-clockwise polygon
        es.ny = float(-d.x());
        es.depth_mm = float(pt.depth_mm);
        es.solid = int16_t(si);
        if (record) {
          sc.points[size_t(j)] = pt;
          sc.samples[size_t(j)] = es;
        }
      }
      const Eigen::Vector2d& p = pt.px;
      const double depth = pt.depth_mm;

      // Solids sharing a joint with si: at that end, the cap edge is internal
      // to the hand wherever the neighbour covers it, whatever the depths
      // (the joint bit). Any other candidate must be nearer somewhere.
      const uint32_t joint = pt.cap == 0 ? parent_bit : pt.cap == 1 ? child_bit : 0;
      const double hide_depth = depth - config_.occlusion_tolerance_mm;
      bool hidden = false;
      const Eigen::Vector3d ray((p.x() - camera_.cx) * inv_fx, (p.y() - camera_.cy) * inv_fy, 1.0);
      for (uint32_t m = cs.mask(p.x(), p.y(), hide_depth, joint); m && !hidden; m &= m - 1) {
        const int c = __builtin_ctz(m);
        const int sj = cs.solid[c];
        if (joint >> c & 1) {
          hidden = inside(out.outlines[sj], p.x(), p.y());
        } else {
          if (!prepared[sj]) {
            targets[sj].prepare(out.pose.solids[sj]);
            prepared[sj] = true;
          }
          hidden = targets[sj].hides(ray, hide_depth);
        }
      }
      es.visible = !hidden;
      visible += !hidden;
    }
    if (record) sc.has_points = true;
  }
  out.num_visible = visible;
}

void Projector::compute_silhouette(ProjectedHand& out) const {
  out.silhouette.clear();
  const int H = camera_.height, W = camera_.width;
  double y_lo = std::numeric_limits<double>::infinity(), y_hi = -y_lo;
  for (const Outline& o : out.outlines)
    if (o.size >= 3) {
      y_lo = std::min(y_lo, o.y_min);
      y_hi = std::max(y_hi, o.y_max);
    }
  if (!(y_lo <= y_hi)) return;
  // Rows are counted from row0, a multiple of the step: the sampled rows are
  // those with r % step == 0.
  const int step = config_.silhouette_row_step;
  const int row0 = round_up(std::max(0, int(std::ceil(y_lo))), step);
  const int row1 = std::min(H - 1, int(std::floor(y_hi)));
  if (row0 > row1) return;
  const int rows = row1 - row0 + 1;
  // Per row: up to one [x_begin, x_end) interval per solid, and their count.
  const size_t need = size_t(rows) * kNumSolids * 2;
  if (out.row_intervals.size() < need) out.row_intervals.resize(need);
  if (out.row_count.size() < size_t(rows)) out.row_count.resize(rows);
  if (out.row_lo.size() < size_t(rows)) {
    out.row_lo.resize(rows);
    out.row_hi.resize(rows);
  }
  int* iv = out.row_intervals.data();
  int* count = out.row_count.data();
  double* lo = out.row_lo.data();
  double* hi = out.row_hi.data();
  std::fill(count, count + rows, 0);
  constexpr double kInf = std::numeric_limits<double>::infinity();

  for (int si = 0; si < kNumSolids; ++si) {
    const Outline& o = out.outlines[si];
    if (o.size < 3) continue;
    SolidCache& sc = out.cache[si];
    if (out.reused[si]) {
      for (size_t i = 0; i < sc.rows.size(); i += 2) {
        if (sc.rows[i + 1] <= sc.rows[i]) continue;
        const int r = sc.row_first + int(i / 2) - row0;
        int* slot = iv + 2 * (size_t(r) * kNumSolids + count[r]++);
        slot[0] = sc.rows[i];
        slot[1] = sc.rows[i + 1];
      }
      continue;
    }
    // This solid's rows (pixel centres y in [y_min, y_max]), relative to row0.
    // They do not depend on row0 and row1: those bound every solid's rows.
    const int r0 = std::max(row0, int(std::ceil(o.y_min))) - row0;
    const int r1 = std::min(row1, int(std::floor(o.y_max))) - row0;
    const bool record = out.recording[si];
    if (record) {
      sc.row_first = r0 + row0;
      sc.rows.assign(size_t(std::max(0, 2 * (r1 - r0 + 1))), 0);
      sc.has_rows = true;
    }
    if (r0 > r1) continue;
    const double y_first = r0 + row0, y_last = r1 + row0;
    for (int r = round_up(r0, step); r <= r1; r += step) {
      lo[r] = kInf;
      hi[r] = -kInf;
    }
    // Each edge's crossings of the row centres give the row's extent. The
    // outline is counter-clockwise in pixel coordinates (y down), so edges
    // going down (dy > 0) bound the rows on the right and edges going up on
    // the left: each crossing moves one end of its row, not both. (Taking
    // min and max of both ends gave the same rows, except a sliver row where
    // rounding puts the two crossings ~1e-13 px apart in the wrong order.)
    for (int e = 0; e < o.size; ++e) {
      const Eigen::Vector2d& a = o.px[e];
      const Eigen::Vector2d& b = o.px[e + 1 == o.size ? 0 : e + 1];
      const double dy = b.y() - a.y();
      // Clamped to the solid's rows first, so the integer conversion is safe.
      const int ea = ceil_int(std::clamp(std::min(a.y(), b.y()), y_first, y_last + 1)) - row0;
      const int eb = floor_int(std::clamp(std::max(a.y(), b.y()), y_first - 1, y_last)) - row0;
      if (ea > eb) continue;
      if (std::abs(dy) < 1e-12) {  // horizontal edge lying on a row centre
        if (ea % step != 0) continue;
        lo[ea] = std::min(lo[ea], std::min(a.x(), b.x()));
        hi[ea] = std::max(hi[ea], std::max(a.x(), b.x()));
        continue;
      }
      const double slope = (b.x() - a.x()) / dy;
      const int first = round_up(ea, step);
      if (dy > 0)
        for (int r = first; r <= eb; r += step)
          hi[r] = std::max(hi[r], a.x() + (r + row0 - a.y()) * slope);
      else
        for (int r = first; r <= eb; r += step)
          lo[r] = std::min(lo[r], a.x() + (r + row0 - a.y()) * slope);
    }
    for (int r = round_up(r0, step); r <= r1; r += step) {
      if (!(lo[r] <= hi[r])) continue;
      // Pixel centres inside or on the boundary.
      const int xb = ceil_int(std::clamp(lo[r], 0.0, double(W)));
      const int xe = std::min(W, floor_int(std::clamp(hi[r], -1.0, double(W))) + 1);
      if (xe <= xb) continue;
      if (record) {
        sc.rows[size_t(2 * (r - r0))] = xb;
        sc.rows[size_t(2 * (r - r0) + 1)] = xe;
      }
      int* slot = iv + 2 * (size_t(r) * kNumSolids + count[r]++);
      slot[0] = xb;
      slot[1] = xe;
    }
  }
  // Union of each row's intervals: insertion sort by x_begin in place in the
  // scratch rows (at most kNumSolids each), then merge.
  for (int r = 0; r < rows; r += step) {
    const int n = count[r];
    if (n == 0) continue;
    int* a = iv + 2 * size_t(r) * kNumSolids;
    for (int i = 1; i < n; ++i) {
      const int xb = a[2 * i], xe = a[2 * i + 1];
      int pos = i;
      for (; pos > 0 && a[2 * pos - 2] > xb; --pos) {
        a[2 * pos] = a[2 * pos - 2];
        a[2 * pos + 1] = a[2 * pos - 1];
      }
      a[2 * pos] = xb;
      a[2 * pos + 1] = xe;
    }
    for (int i = 0; i < n;) {
      const int xb = a[2 * i];
      int xe = a[2 * i + 1];
      for (++i; i < n && a[2 * i] <= xe; ++i) xe = std::max(xe, a[2 * i + 1]);
      out.silhouette.push_back(RowSpan{r + row0, xb, xe});
    }
  }
}

void Projector::rasterise(const Silhouette& silhouette, uint8_t* mask, int x0, int y0, int cols,
                          int rows, int stride) {
  for (int r = 0; r < rows; ++r)
    std::fill(mask + size_t(r) * stride, mask + size_t(r) * stride + cols, 0);
  for (const RowSpan& s : silhouette) {
    const int r = s.y - y0;
    if (r < 0 || r >= rows) continue;
    const int xb = std::max(s.x_begin - x0, 0), xe = std::min(s.x_end - x0, cols);
    if (xe > xb) std::fill(mask + size_t(r) * stride + xb, mask + size_t(r) * stride + xe, 1);
  }
}

}  // namespace handtrack
