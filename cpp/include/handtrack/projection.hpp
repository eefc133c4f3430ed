// Projection of the hand model into the image: the outline of every solid
// as a convex polygon, K edge samples with outward normals and
// self-occlusion, and the model silhouette as row spans.
//
// A frustum is convex, and its outline is made of the two generator lines
// through the lateral tangent points and, between them, one arc of each cap
// rim (where exactly one of the two faces meeting at the rim faces the
// camera). The tangent points are solved for exactly; each arc is sampled at
// the angles of a regular m-gon (`circle_points`, or fewer within
// `circle_tolerance_px`), so the outline is inscribed in the true one. The
// palm slab's outline is the 2-D convex hull of its projected corners (a
// perspective projection maps the hull of points in front of the camera to
// the hull of their images).
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "handtrack/camera.hpp"
#include "handtrack/hand_model.hpp"
#include "handtrack/samples.hpp"

namespace handtrack {

class EdgeTable;  // edge_table.hpp

struct ProjectionConfig {
  int num_samples = 200;   // K: edge samples over the whole hand
  int circle_points = 16;  // points per cap circle (4..64); the most, if adaptive
  // Adaptive cap polygons: > 0 gives each frustum the fewest points (a
  // multiple of 4, at most circle_points) whose polygon stays within this
  // distance of its cap circles in the image (the sagitta r_px (1 - cos(pi/m))
  // of the nearer, larger cap). 0: every cap has circle_points points.
  // 0.25 px: 12-gons for most fingers at 320x240, the 16-gon's one-step
  // accuracy (BENCHMARKS.md), 6 % fewer instructions per evaluation.
  double circle_tolerance_px = 0.25;
  double near_mm = 10.0;                // solids with any point closer than this are dropped
  double occlusion_tolerance_mm = 0.5;  // a solid must be this much nearer to hide a sample
  // Frustum outlines by the general convex hull of the 2m cap points (sort +
  // monotone chain) instead of the direct outline (tangent points and cap
  // arcs). Both are inscribed in the true outline within the cap polygons'
  // tolerance (tests compare the two); the hull is slower and misses the
  // tangent points: for tests and benchmarks. The palm slab, and a frustum
  // with a cap seen nearly edge-on, always take the general hull.
  bool general_hull = false;
  // Reuse a solid's outline, sample points and rows between calls while its
  // geometry is unchanged (SolidCache): the palm while the global pose is
  // held, the held digits of the output polish. Same results; off only to
  // measure what it saves.
  bool reuse_solids = true;
  // The silhouette on every row_step-th image row only (rows y % row_step ==
  // 0), for a likelihood that estimates the XOR area from those rows (the
  // HandEvaluator passes the step on). 1: every row, the paper's XOR; 2 skips
  // half the row spans, the largest part of the silhouette's cost. 1..8.
  int silhouette_row_step = 1;
  void validate() const;
};

constexpr int kMaxOutlineVertices = 2 * 64;

// The projected outline of one solid: a convex polygon, counter-clockwise in
// pixel coordinates (positive shoelace area), with the depth of the 3-D
// point behind each vertex and which cap it came from.
struct Outline {
  int size = 0;  // 0: solid not projected (behind the near plane)
  std::array<Eigen::Vector2d, kMaxOutlineVertices> px;
  std::array<double, kMaxOutlineVertices> depth_mm;
  std::array<int8_t, kMaxOutlineVertices> cap;        // 0 proximal, 1 distal, -1 slab corner
  double x_min = 0, x_max = 0, y_min = 0, y_max = 0;  // bounding box (px)
  std::array<double, kMaxOutlineVertices> edge_px;    // length of edge i -> i + 1 (px)
  double perimeter_px = 0;
  double z_min_mm = 0;  // nearest point of the solid: it can hide nothing nearer
  double z_max_mm = 0;  // farthest outline vertex
};

// An edge sample before the occlusion test, in the precision the test uses.
struct OutlinePoint {
  Eigen::Vector2d px;
  double depth_mm = 0;
  int8_t cap = -1;  // the cap the outline edge lies on, -1 for a lateral edge
};

// What projection keeps of one solid between calls on one workspace. A finger
// search holds the global pose, so the palm's outline, sample points and
// silhouette rows stay the same from one evaluation to the next, and the
// output polish's digit blocks move one digit and hold the other four. A
// solid's are recorded the second time in a row its geometry is the same,
// and reused while it stays bitwise that (and the Projector the same). Only
// the samples' occlusion is tested again: other solids move.
struct SolidCache {
  uint64_t projector_id = 0;  // Projector::id() it was computed by; 0: nothing cached
  // The geometry: a frustum's a, b, ra, rb (8 values) or the slab's corners (24).
  std::array<double, 24> key{};
  bool has_points = false, has_rows = false;
  std::vector<OutlinePoint> points;  // the solid's edge samples
  std::vector<EdgeSample> samples;   // the same as stored (visibility aside)
  int row_first = 0;                 // image row of rows[0]
  std::vector<int> rows;             // [x_begin, x_end) per row; x_end <= x_begin: none
};

// Everything projection produces for one state. Reused across calls: after
// the first call nothing is allocated.
struct ProjectedHand {
  HandPose pose;
  std::array<Outline, kNumSolids> outlines;
  EdgeSamples samples;    // K samples, solid-major
  Silhouette silhouette;  // clipped to the image
  int num_visible = 0;
  // Per solid, whether the last project() reused it from `cache` (its outline
  // is the one already in `outlines`), or recorded it there (the second call
  // in a row with the same solid).
  std::array<bool, kNumSolids> reused{}, recording{};
  bool any_reused() const { return std::find(reused.begin(), reused.end(), true) != reused.end(); }
  bool any_recording() const {
    return std::find(recording.begin(), recording.end(), true) != recording.end();
  }
  std::array<SolidCache, kNumSolids> cache;
  // The edge sums of the reused solids' samples (HandEvaluator), one per sample.
  EdgeSumMemo edge_sums;
  // The edge table of the last evaluation's observation (HandEvaluator), so
  // that evaluations look it up without taking the observation's lock.
  std::shared_ptr<const EdgeTable> edge_table;
  // Scratch for the silhouette: per row, each solid's interval and extents.
  std::vector<int> row_intervals, row_count;
  std::vector<double> row_lo, row_hi;
};

class Projector {
 public:
  Projector(const HandModel& model, const Camera& camera, const ProjectionConfig& config = {});

  const HandModel& model() const { return model_; }
  const Camera& camera() const { return camera_; }
  const ProjectionConfig& config() const { return config_; }
  // Edge samples allotted to each solid (sums to config.num_samples).
  const std::array<int, kNumSolids>& samples_per_solid() const { return samples_per_solid_; }
  // Distinct for every Projector constructed (copies share it: same model,
  // camera and config); keys what a workspace caches (PalmCache).
  uint64_t id() const { return id_; }

  // Forward kinematics + outlines + edge samples + occlusion + silhouette.
  void project(const double* state, ProjectedHand& out) const;
  // The same steps one at a time, for callers that move only some solids.
  void compute_outlines(ProjectedHand& out) const;
  void compute_edge_samples(ProjectedHand& out) const;
  void compute_silhouette(ProjectedHand& out) const;

  // Fill `mask` (uint8, `rows` x `cols`, row stride `stride`) with 1 inside the
  // silhouette, 0 elsewhere; the mask covers the image region whose top-left
  // pixel is (x0, y0).
  static void rasterise(const Silhouette& silhouette, uint8_t* mask, int x0, int y0, int cols,
                        int rows, int stride);

 private:
  HandModel model_;
  Camera camera_;
  ProjectionConfig config_;
  std::array<int, kNumSolids> samples_per_solid_{};
  uint64_t id_ = 0;
  // cos/sin of 2 pi i / m for every m in [4, circle_points], m's table at
  // offset circle_offset_[m]; sagitta_[m] = 1 - cos(pi / m).
  std::vector<double> cos_, sin_;
  std::array<int, kMaxOutlineVertices / 2 + 1> circle_offset_{};
  std::array<double, kMaxOutlineVertices / 2 + 1> sagitta_{};
  int cap_points(const Solid& s) const;
};

// Wall time of each step of Projector::project, in microseconds per state:
// the best of `rounds` passes over the n states (row-major, n x 26), on the
// calling thread, one workspace for all (so reuse_solids acts as in a
// search). Callgrind counts instructions, not time, and this VM has no
// hardware counters: this says where the time goes (bench/projection_stages.py).
struct ProjectionStageTimes {
  double forward_us = 0, outlines_us = 0, edge_samples_us = 0, silhouette_us = 0;
};
ProjectionStageTimes time_projection_stages(const Projector& projector, const double* states, int n,
                                            int rounds);

}  // namespace handtrack
