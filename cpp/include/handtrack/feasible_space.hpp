// The feasible configuration space Ψ = {θ_i, i = 1..N_C} (paper Sec. 2): finger
// configurations recorded with a data glove, indexed by a FLANN kd-tree so that
// [θ]⁺ = argmin_{θ'∈Ψ} ‖θ − θ'‖ (Sec. 3.2) is fast.
//
// Class invariant: immutable after construction; every const query is
// thread-safe (FLANN's findNeighbors keeps its search state on the stack), so
// one FeasibleSpace can serve all simplices of a batched Nelder-Mead call.
// Copies are cheap and share the same samples and index.
#pragma once

#include <cstddef>
#include <memory>
#include <string>

#include "handtrack/types.hpp"

namespace handtrack {

// Which FLANN index answers the queries.
struct FeasibleIndexParams {
  enum class Type {
    // One kd-tree searched exactly (FLANN_INDEX_KDTREE_SINGLE): recall 1.0 and
    // deterministic. Default: on glove data it is also the fastest measured
    // (see BENCHMARKS.md).
    kKdTreeSingleExact,
    // FLANN's randomized kd-trees (FLANN_INDEX_KDTREE) searched with a budget of
    // `checks` leaves: approximate. FLANN seeds the tree construction from
    // std::random_device, so two builds differ; save() fixes a forest.
    kRandomizedKdTrees,
  };
  Type type = Type::kKdTreeSingleExact;
  int trees = 4;           // kRandomizedKdTrees only
  int checks = 128;        // kRandomizedKdTrees only; leaves visited per query
  int leaf_max_size = 10;  // kKdTreeSingleExact only
  // kKdTreeSingleExact only: k = 1 queries (nearest(), what NM^d asks) are
  // first put to a second exact tree over the samples in their principal-axes
  // frame (the eigenvectors of their covariance; distances are the same, and
  // the tree then splits where the data spreads, so a query off the data
  // visits several times fewer leaves). Its answer is taken where the nearest
  // sample is unique by a margin far above rounding; otherwise (ties) the main
  // tree answers, as it would alone. So the answers are the main tree's,
  // always. Not saved: load() rebuilds it. 0: no second tree.
  int principal_leaf_max_size = 40;

  static FeasibleIndexParams single_exact() { return {}; }
  static FeasibleIndexParams randomized(int trees, int checks) {
    FeasibleIndexParams p;
    p.type = Type::kRandomizedKdTrees;
    p.trees = trees;
    p.checks = checks;
    return p;
  }
};

class FeasibleSpace {
 public:
  // samples_rad: (N, dim) row-major, N ≥ 1, all finite. Usually dim = 20, the
  // finger angles state[6:26] in radians. The samples are copied.
  explicit FeasibleSpace(const ConstRowMatrixRef& samples_rad,
                         const FeasibleIndexParams& params = FeasibleIndexParams());

  int dim() const;
  std::ptrdiff_t size() const;
  const FeasibleIndexParams& params() const;
  // Pointer to sample i (dim() doubles); i in [0, size()).
  const double* sample(std::ptrdiff_t i) const;
  // All samples, (N, dim).
  Eigen::Map<const RowMatrixXd> samples() const;

  // [θ]⁺: index of the sample nearest to theta (dim() doubles, finite).
  // Optional: squared distance to it.
  std::ptrdiff_t nearest(const double* theta, double* dist2 = nullptr) const;
  // The k nearest samples, nearest first; indices and dist2 hold k entries.
  // Requires 1 ≤ k ≤ size().
  void knn(const double* theta, int k, std::ptrdiff_t* indices, double* dist2) const;

  // Batched: queries (M, dim) → indices (M, k) and squared distances (M, k),
  // on up to `num_threads` OpenMP threads (0 = OpenMP default). Results do not
  // depend on the thread count.
  void knn_batch(const ConstRowMatrixRef& queries, int k, Eigen::Ref<RowMatrixXi> indices,
                 Eigen::Ref<RowMatrixXd> dist2, int num_threads = 0) const;

  // The k nearest samples of each query as a set: (M, k) indices in increasing
  // order, not nearest first. By brute force, for large k (thousands: several
  // per cent of Ψ, where a kd-tree would visit most leaves anyway). Distances
  // in float32, sum_j (s_j - θ_j)² added in the order j = 0..dim-1; of samples
  // exactly as far as the k-th, the lowest indices. So the set is the same on
  // every x86-64 CPU and for any thread count (a BLAS product or numpy's
  // SIMD-dispatched argpartition are not).
  void nearest_set_batch(const ConstRowMatrixRef& queries, int k, Eigen::Ref<RowMatrixXi> indices,
                         int num_threads = 0) const;

  // Binary file: a small header, the samples, then FLANN's own index
  // serialisation, so a randomized forest is reproduced exactly on load; a
  // trailer (length + FNV-1a hash) lets load() refuse damaged files with
  // std::invalid_argument before FLANN's loader sees them.
  void save(const std::string& path) const;
  static FeasibleSpace load(const std::string& path);

 private:
  struct Impl;
  explicit FeasibleSpace(std::shared_ptr<const Impl> impl);
  std::shared_ptr<const Impl> impl_;
};

}  // namespace handtrack
