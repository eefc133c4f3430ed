#include "handtrack/projection.hpp"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>

#include "handtrack/error.hpp"

namespace handtrack {
namespace {

struct HullPoint {
  Eigen::Vector2d px;
  double depth;
  int8_t cap;
};

double cross(const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return (a.x() - o.x()) * (b.y() - o.y()) - (a.y() - o.y()) * (b.x() - o.x());
}

// Andrew's monotone chain. Written here (not cv::convexHull) because we must
// carry each vertex's depth and cap tag along, and it runs ~16 times per
// likelihood evaluation on <= 128 points with no allocation.
void convex_hull(HullPoint* pts, int n, Outline& out) {
  std::sort(pts, pts + n, [](const HullPoint& a, const HullPoint& b) {
    return a.px.x() < b.px.x() || (a.px.x() == b.px.x() && a.px.y() < b.px.y());
  });
  std::array<int, kMaxOutlineVertices + 1> hull;
  int k = 0;
  for (int i = 0; i < n; ++i) {  // lower chain
    while (k >= 2 && cross(pts[hull[k - 2]].px, pts[hull[k - 1]].px, pts[i].px) <= 0) --k;
    hull[k++] = i;
  }
  for (int i = n - 2, lower = k + 1; i >= 0; --i) {  // upper chain
    while (k >= lower && cross(pts[hull[k - 2]].px, pts[hull[k - 1]].px, pts[i].px) <= 0) --k;
    hull[k++] = i;
  }
  out.size = std::max(k - 1, 0);
  out.perimeter_px = 0;
  out.x_min = out.y_min = std::numeric_limits<double>::infinity();
  out.x_max = out.y_max = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < out.size; ++i) {
    const HullPoint& p = pts[hull[i]];
    out.px[i] = p.px;
    out.depth_mm[i] = p.depth;
    out.cap[i] = p.cap;
    out.x_min = std::min(out.x_min, p.px.x());
    out.x_max = std::max(out.x_max, p.px.x());
    out.y_min = std::min(out.y_min, p.px.y());
    out.y_max = std::max(out.y_max, p.px.y());
  }
  for (int i = 0; i < out.size; ++i)
    out.perimeter_px += (out.px[(i + 1) % out.size] - out.px[i]).norm();
}

// Strictly inside a counter-clockwise convex polygon.
bool inside(const Outline& o, double x, double y) {
  if (x <= o.x_min || x >= o.x_max || y <= o.y_min || y >= o.y_max) return false;
  const Eigen::Vector2d p(x, y);
  for (int i = 0; i < o.size; ++i)
    if (cross(o.px[i], o.px[(i + 1) % o.size], p) <= 0) return false;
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
  require(std::isfinite(near_mm) && near_mm > 0, "near_mm", "a positive distance",
          std::to_string(near_mm));
  require(std::isfinite(occlusion_tolerance_mm) && occlusion_tolerance_mm >= 0,
          "occlusion_tolerance_mm", "a non-negative distance",
          std::to_string(occlusion_tolerance_mm));
}

Projector::Projector(const HandModel& model, const Camera& camera, const ProjectionConfig& config)
    : model_(model), camera_(camera), config_(config) {
  camera_.validate();
  config_.validate();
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

  const int m = config_.circle_points;
  cos_.resize(m);
  sin_.resize(m);
  for (int i = 0; i < m; ++i) {
    cos_[i] = std::cos(2 * M_PI * i / m);
    sin_[i] = std::sin(2 * M_PI * i / m);
  }
}

void Projector::project(const double* state, ProjectedHand& out) const {
  model_.forward(state, out.pose);
  compute_outlines(out);
  compute_edge_samples(out);
  compute_silhouette(out);
}

void Projector::compute_outlines(ProjectedHand& out) const {
  std::array<HullPoint, kMaxOutlineVertices> pts;
  const int m = config_.circle_points;
  for (int si = 0; si < kNumSolids; ++si) {
    const Solid& s = out.pose.solids[si];
    Outline& o = out.outlines[si];
    int n = 0;
    double z_min = std::numeric_limits<double>::infinity();
    auto add = [&](const Eigen::Vector3d& p, int8_t cap) {
      z_min = std::min(z_min, p.z());
      pts[n++] = {camera_.project(p), p.z(), cap};
    };
    if (s.kind == Solid::Kind::kSlab) {
      for (const auto& c : s.corners) add(c, -1);
    } else {
      const Eigen::Vector3d u = (s.b - s.a).normalized();
      const Eigen::Vector3d mid = 0.5 * (s.a + s.b);
      // e1 perpendicular to the axis and to the viewing ray: the lateral
      // tangent points sit at angles 0 and pi of every cap circle.
      Eigen::Vector3d e1 = u.cross(mid);
      if (e1.squaredNorm() < 1e-18) e1 = u.unitOrthogonal();
      e1.normalize();
      const Eigen::Vector3d e2 = u.cross(e1);
      for (int i = 0; i < m; ++i) add(s.a + s.ra * (cos_[i] * e1 + sin_[i] * e2), 0);
      for (int i = 0; i < m; ++i) add(s.b + s.rb * (cos_[i] * e1 + sin_[i] * e2), 1);
    }
    if (z_min < config_.near_mm) {
      o.size = 0;
      continue;
    }
    convex_hull(pts.data(), n, o);
    o.z_min_mm = z_min;
  }
}

void Projector::compute_edge_samples(ProjectedHand& out) const {
  const auto& parent = HandModel::solid_parent();
  out.samples.resize(config_.num_samples);
  int k = 0, visible = 0;
  for (int si = 0; si < kNumSolids; ++si) {
    const Outline& o = out.outlines[si];
    const int n = samples_per_solid_[si];
    // Solids that may cover part of this outline: bounding boxes overlap
    // (1 px margin) and some part is nearer than this solid's farthest point.
    std::array<int, kNumSolids> candidates;
    int num_candidates = 0;
    if (o.size >= 3) {
      double z_max = 0;
      for (int i = 0; i < o.size; ++i) z_max = std::max(z_max, o.depth_mm[i]);
      for (int sj = 0; sj < kNumSolids; ++sj) {
        const Outline& q = out.outlines[sj];
        if (sj == si || q.size < 3 || q.x_min - 1 > o.x_max || q.x_max + 1 < o.x_min ||
            q.y_min - 1 > o.y_max || q.y_max + 1 < o.y_min)
          continue;
        const bool neighbour = sj == parent[si] || parent[sj] == si;
        if (!neighbour && q.z_min_mm >= z_max - config_.occlusion_tolerance_mm) continue;
        candidates[num_candidates++] = sj;
      }
    }
    if (o.size < 3 || o.perimeter_px <= 0) {
      for (int j = 0; j < n; ++j, ++k)
        out.samples[k] = EdgeSample{0, 0, 0, 0, 0, int16_t(si), false};
      continue;
    }
    // Solids sharing a joint with si: at that end, the cap edge is internal
    // to the hand wherever the neighbour covers it, whatever the depths.
    const int child = (si != kPalmSolid && (si - 1) % kBonesPerDigit < 2) ? si + 1 : -1;
    const double step = o.perimeter_px / n;
    int edge = 0;
    double edge_start = 0, edge_len = (o.px[1] - o.px[0]).norm();
    for (int j = 0; j < n; ++j, ++k) {
      const double s = (j + 0.5) * step;
      while (s > edge_start + edge_len && edge < o.size - 1) {
        edge_start += edge_len;
        ++edge;
        edge_len = (o.px[(edge + 1) % o.size] - o.px[edge]).norm();
      }
      const int e1 = (edge + 1) % o.size;
      const double t = edge_len > 0 ? std::clamp((s - edge_start) / edge_len, 0.0, 1.0) : 0.0;
      const Eigen::Vector2d p = (1 - t) * o.px[edge] + t * o.px[e1];
      const Eigen::Vector2d d = edge_len > 0 ? Eigen::Vector2d((o.px[e1] - o.px[edge]) / edge_len)
                                             : Eigen::Vector2d(1, 0);
      const double depth = (1 - t) * o.depth_mm[edge] + t * o.depth_mm[e1];
      const int8_t cap = o.cap[edge] == o.cap[e1] ? o.cap[edge] : int8_t(-1);

      bool hidden = false;
      const Eigen::Vector3d ray = camera_.ray(p.x(), p.y());
      for (int c = 0; c < num_candidates && !hidden; ++c) {
        const int sj = candidates[c];
        const Outline& q = out.outlines[sj];
        if (p.x() < q.x_min - 1 || p.x() > q.x_max + 1 || p.y() < q.y_min - 1 ||
            p.y() > q.y_max + 1)
          continue;
        const bool joint_cap = (cap == 0 && sj == parent[si]) || (cap == 1 && sj == child);
        if (joint_cap) {
          hidden = inside(q, p.x(), p.y());
        } else if (q.z_min_mm < depth - config_.occlusion_tolerance_mm) {
          hidden = out.pose.solids[sj].entry_depth(ray) < depth - config_.occlusion_tolerance_mm;
        }
      }
      EdgeSample& es = out.samples[k];
      es.x_px = float(p.x());
      es.y_px = float(p.y());
      es.nx = float(d.y());  // outward normal of a counter-clockwise polygon
      es.ny = float(-d.x());
      es.depth_mm = float(depth);
      es.solid = int16_t(si);
      es.visible = !hidden;
      visible += !hidden;
    }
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
  const int row0 = std::max(0, int(std::ceil(y_lo)));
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
    // This solid's rows (pixel centres y in [y_min, y_max]), relative to row0.
    const int r0 = std::max(row0, int(std::ceil(o.y_min))) - row0;
    const int r1 = std::min(row1, int(std::floor(o.y_max))) - row0;
    if (r0 > r1) continue;
    for (int r = r0; r <= r1; ++r) {
      lo[r] = kInf;
      hi[r] = -kInf;
    }
    // Each edge's crossings of the row centres give the row's extent.
    for (int e = 0; e < o.size; ++e) {
      const Eigen::Vector2d& a = o.px[e];
      const Eigen::Vector2d& b = o.px[e + 1 == o.size ? 0 : e + 1];
      const double dy = b.y() - a.y();
      const int ea = std::max(r0, int(std::ceil(std::min(a.y(), b.y()))) - row0);
      const int eb = std::min(r1, int(std::floor(std::max(a.y(), b.y()))) - row0);
      if (ea > eb) continue;
      if (std::abs(dy) < 1e-12) {  // horizontal edge lying on a row centre
        lo[ea] = std::min(lo[ea], std::min(a.x(), b.x()));
        hi[ea] = std::max(hi[ea], std::max(a.x(), b.x()));
        continue;
      }
      const double slope = (b.x() - a.x()) / dy;
      for (int r = ea; r <= eb; ++r) {
        const double x = a.x() + (r + row0 - a.y()) * slope;
        lo[r] = std::min(lo[r], x);
        hi[r] = std::max(hi[r], x);
      }
    }
    for (int r = r0; r <= r1; ++r) {
      if (!(lo[r] <= hi[r])) continue;
      // Pixel centres inside or on the boundary.
      const int xb = std::max(0, int(std::ceil(lo[r])));
      const int xe = std::min(W, int(std::floor(hi[r])) + 1);
      if (xe <= xb) continue;
      int* slot = iv + 2 * (size_t(r) * kNumSolids + count[r]++);
      slot[0] = xb;
      slot[1] = xe;
    }
  }
  // Union of each row's intervals (insertion sort: at most kNumSolids).
  for (int r = 0; r < rows; ++r) {
    const int n = count[r];
    if (n == 0) continue;
    std::array<std::pair<int, int>, kNumSolids> a;
    const int* row = iv + 2 * size_t(r) * kNumSolids;
    for (int i = 0; i < n; ++i) {
      int pos = i;
      while (pos > 0 && a[pos - 1].first > row[2 * i]) {
        a[pos] = a[pos - 1];
        --pos;
      }
      a[pos] = {row[2 * i], row[2 * i + 1]};
    }
    for (int i = 0; i < n;) {
      const int xb = a[i].first;
      int xe = a[i].second;
      for (++i; i < n && a[i].first <= xe; ++i) xe = std::max(xe, a[i].second);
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
