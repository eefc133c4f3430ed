#include "handtrack/feasible_space.hpp"

#include <omp.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <exception>
#include <flann/flann.hpp>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <vector>

#include "handtrack/error.hpp"

namespace handtrack {

namespace {

using Distance = flann::L2<double>;  // squared Euclidean distances
using Index = flann::NNIndex<Distance>;

// Version 2 ends with a trailer (length and FNV-1a hash of everything between
// the signature and the trailer): FLANN's loader is not safe on damaged input
// (it throws from a destructor, i.e. std::terminate), so it only ever sees
// bytes that hash to what save() wrote.
constexpr char kMagic[8] = {'H', 'T', 'F', 'S', 'P', 'C', '0', '2'};

std::uint64_t fnv1a(const unsigned char* p, size_t n) {
  std::uint64_t h = 14695981039346656037ull;
  for (size_t i = 0; i < n; ++i) h = (h ^ p[i]) * 1099511628211ull;
  return h;
}

flann::IndexParams to_flann(const FeasibleIndexParams& p) {
  if (p.type == FeasibleIndexParams::Type::kKdTreeSingleExact)
    return flann::KDTreeSingleIndexParams(p.leaf_max_size, /*reorder=*/true);
  return flann::KDTreeIndexParams(p.trees);
}

void check_params(const FeasibleIndexParams& p) {
  if (p.type == FeasibleIndexParams::Type::kRandomizedKdTrees) {
    require(p.trees >= 1, "trees", "at least 1", std::to_string(p.trees));
    require(p.checks >= 1, "checks", "at least 1", std::to_string(p.checks));
  } else {
    require(p.leaf_max_size >= 1, "leaf_max_size", "at least 1", std::to_string(p.leaf_max_size));
    require(p.principal_leaf_max_size >= 0, "principal_leaf_max_size", "at least 0 (0: none)",
            std::to_string(p.principal_leaf_max_size));
  }
}

void require_finite_row(const double* x, int n, const char* name) {
  for (int j = 0; j < n; ++j)
    if (!std::isfinite(x[j]))
      throw_invalid(std::string(name) + ": expected finite values, got NaN or inf at entry " +
                    std::to_string(j));
}

// The argument checks shared by the batched queries: (M, dim) finite queries,
// 1 <= k <= size, and an (M, k) result.
void check_batch(const ConstRowMatrixRef& queries, int k, const Eigen::Ref<RowMatrixXi>& indices,
                 int dim, std::ptrdiff_t size) {
  require(queries.cols() == dim, "queries", "(M, " + std::to_string(dim) + ")",
          "(" + std::to_string(queries.rows()) + ", " + std::to_string(queries.cols()) + ")");
  require(k >= 1 && k <= size, "k", "1 <= k <= " + std::to_string(size), std::to_string(k));
  require(indices.rows() == queries.rows() && indices.cols() == k, "indices",
          "(M, k) matching queries", "a different shape");
  for (Eigen::Index i = 0; i < queries.rows(); ++i)
    require_finite_row(queries.data() + i * queries.outerStride(), dim, "queries");
}

// The k smallest of d[0, n) (all finite, 1 <= k <= n) as indices in
// increasing order; of values equal to the k-th smallest, the lowest indices.
// std::nth_element over all n costs ~10 cycles an element (its partition
// branches are coin flips), so: a bound from every 16th element, a little
// above the k-th's expected rank; one branch-free pass keeps the elements at or
// below it, in index order; the exact k-th among those few; then the pick. If
// the bound keeps fewer than k (a rare unrepresentative subsample), all n are
// candidates.
struct SmallestK {
  std::vector<float> value, sorted;
  std::vector<int> index;

  void operator()(const float* d, std::ptrdiff_t n, int k, int* out) {
    constexpr std::ptrdiff_t kStride = 16;
    value.resize(size_t(n) + 1);
    index.resize(size_t(n) + 1);
    std::ptrdiff_t c = 0;
    const std::ptrdiff_t m = n / kStride;
    if (m >= 64) {
      sorted.resize(size_t(m));
      for (std::ptrdiff_t i = 0; i < m; ++i) sorted[size_t(i)] = d[i * kStride];
      const std::ptrdiff_t r = k / kStride;
      const std::ptrdiff_t rank = std::min(m - 1, r + 3 * std::ptrdiff_t(std::sqrt(double(r))) + 8);
      std::nth_element(sorted.begin(), sorted.begin() + rank, sorted.end());
      const float bound = sorted[size_t(rank)];
      for (std::ptrdiff_t i = 0; i < n; ++i) {
        value[size_t(c)] = d[i];
        index[size_t(c)] = int(i);
        c += d[i] <= bound;
      }
    }
    if (c < k) {
      std::copy(d, d + n, value.begin());
      std::iota(index.begin(), index.begin() + n, 0);
      c = n;
    }
    sorted.assign(value.begin(), value.begin() + c);
    std::nth_element(sorted.begin(), sorted.begin() + (k - 1), sorted.end());
    const float kth = sorted[size_t(k - 1)];
    int ties = k;  // of the candidates exactly as far as the k-th, as many as fit
    for (std::ptrdiff_t j = 0; j < c; ++j) ties -= value[size_t(j)] < kth;
    int taken = 0;
    for (std::ptrdiff_t j = 0; j < c && taken < k; ++j) {
      const float v = value[size_t(j)];
      if (v < kth) {
        out[taken++] = index[size_t(j)];
      } else if (v == kth && ties > 0) {
        out[taken++] = index[size_t(j)];
        --ties;
      }
    }
  }
};

// What the principal-axes tree must tell: the nearest sample, and whether
// another lies within margin(best) of it. A k = 2 search bounds itself by the
// runner-up's distance; this one by the nearest's plus that margin (and a
// hair more, so that the decision below sees every runner-up that could
// count), which prunes as a k = 1 search does.
class NearestAndRunnerUp : public flann::ResultSet<double> {
 public:
  explicit NearestAndRunnerUp(double abs_margin) : abs_margin_(abs_margin) {}
  bool full() const override { return best_ < kInf; }
  void addPoint(double dist, size_t index) override {
    if (dist < best_) {
      second_ = best_;
      best_ = dist;
      index_ = index;
      bound_ = (best_ + margin()) * (1.0 + 1e-12);
    } else if (dist < second_) {
      second_ = dist;
    }
  }
  double worstDist() const override { return bound_; }
  // The tie margin of FeasibleSpace::Impl::unique_nearest.
  double margin() const { return 1e-9 * best_ + abs_margin_; }
  // The nearest if no other sample is within margin() of it, else -1: the
  // decision `d2[1] - d2[0] > margin` of the two nearest, whose runner-up,
  // where it could fail, lies within the bound and was seen.
  std::ptrdiff_t unique() const {
    return best_ < kInf && second_ - best_ > margin() ? std::ptrdiff_t(index_) : -1;
  }

 private:
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  double abs_margin_, best_ = kInf, second_ = kInf, bound_ = kInf;
  size_t index_ = 0;
};

}  // namespace

struct FeasibleSpace::Impl {
  int dim = 0;
  std::ptrdiff_t size = 0;
  FeasibleIndexParams params;
  std::vector<double> data;  // (size, dim) row-major; FLANN points into it
  // The samples again as float32, (dim, size) column by column: the layout the
  // brute-force distances of nearest_set_batch vectorise over.
  std::vector<float> columns;
  double max_abs = 0;  // largest |coordinate| of any sample
  std::unique_ptr<Index> index;
  flann::SearchParams search;
  // The principal-axes tree (FeasibleIndexParams::principal_leaf_max_size):
  // sample i is (s_i - mean) * axes, row i of `rotated`.
  Eigen::VectorXd mean;
  Eigen::MatrixXd axes;  // (dim, dim), columns = eigenvectors of the covariance
  std::vector<double> rotated;
  std::unique_ptr<flann::KDTreeSingleIndex<Distance>> principal;

  Impl(std::vector<double> samples, std::ptrdiff_t n, int d, const FeasibleIndexParams& p)
      : dim(d), size(n), params(p), data(std::move(samples)), columns(data.size()) {
    for (std::ptrdiff_t i = 0; i < size; ++i)
      for (int j = 0; j < dim; ++j) {
        const double v = data[size_t(i) * size_t(dim) + size_t(j)];
        columns[size_t(j) * size_t(size) + size_t(i)] = float(v);
        max_abs = std::max(max_abs, std::abs(v));
      }
    flann::Matrix<double> m(data.data(), size_t(size), size_t(dim));
    if (p.type == FeasibleIndexParams::Type::kKdTreeSingleExact)
      index = std::make_unique<flann::KDTreeSingleIndex<Distance>>(m, to_flann(p));
    else
      index = std::make_unique<flann::KDTreeIndex<Distance>>(m, to_flann(p));
    // The single tree ignores `checks` and always searches exactly; the forest
    // stops after `checks` leaves.
    search = flann::SearchParams(p.type == FeasibleIndexParams::Type::kKdTreeSingleExact
                                     ? flann::FLANN_CHECKS_UNLIMITED
                                     : p.checks);
    search.cores = 1;  // parallelism is ours (knn_batch), never FLANN's
  }

  void build_principal() {
    if (params.type != FeasibleIndexParams::Type::kKdTreeSingleExact ||
        params.principal_leaf_max_size == 0 || size < 2)
      return;
    const Eigen::Map<const RowMatrixXd> s(data.data(), size, dim);
    mean = s.colwise().mean().transpose();
    const Eigen::MatrixXd centred = s.rowwise() - mean.transpose();
    const Eigen::MatrixXd cov = centred.transpose() * centred / double(size);
    // Widest axis first: FLANN's distances stop early once a partial sum over
    // the first coordinates exceeds the best so far. Eigen's solver is compiled
    // code (no kernel chosen at run time), and the answers do not depend on the
    // axes anyway: only the speed does.
    axes = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(cov).eigenvectors().rowwise().reverse();
    rotated.resize(data.size());
    Eigen::Map<RowMatrixXd>(rotated.data(), size, dim) = centred * axes;
    flann::Matrix<double> m(rotated.data(), size_t(size), size_t(dim));
    principal = std::make_unique<flann::KDTreeSingleIndex<Distance>>(
        m, flann::KDTreeSingleIndexParams(params.principal_leaf_max_size, /*reorder=*/true));
    principal->buildIndex();
  }

  // The nearest sample by the principal-axes tree if it is unique: its two
  // nearest differ by more than any rounding of the rotation could (it puts
  // ~1e-15 max_abs^2 into a squared distance; the margin is 1e5x that), else -1.
  // (Before session 31: a k = 2 search and `d2[1] - d2[0] > margin`; the same
  // decisions, from fewer leaves.)
  std::ptrdiff_t unique_nearest(const double* theta) const {
    double q[kMaxStackDim];
    for (int j = 0; j < dim; ++j) {
      double v = 0;
      for (int i = 0; i < dim; ++i) v += (theta[i] - mean[i]) * axes(i, j);
      q[j] = v;
    }
    NearestAndRunnerUp result(1e-9 * (1.0 + max_abs * max_abs));
    principal->findNeighbors(result, q, search);
    return result.unique();
  }
  static constexpr int kMaxStackDim = 64;
  bool has_principal() const { return principal != nullptr && dim <= kMaxStackDim; }
};

FeasibleSpace::FeasibleSpace(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}

FeasibleSpace::FeasibleSpace(const ConstRowMatrixRef& samples_rad,
                             const FeasibleIndexParams& params) {
  check_params(params);
  require(samples_rad.rows() >= 1, "samples", "at least one sample (N >= 1)",
          "N = " + std::to_string(samples_rad.rows()));
  require(samples_rad.cols() >= 1, "samples", "at least one column",
          std::to_string(samples_rad.cols()));
  require(samples_rad.rows() < std::numeric_limits<int>::max(), "samples", "fewer than 2^31 rows",
          std::to_string(samples_rad.rows()));
  const std::ptrdiff_t n = samples_rad.rows();
  const int d = int(samples_rad.cols());
  std::vector<double> data(size_t(n) * size_t(d));
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    for (int j = 0; j < d; ++j) {
      const double v = samples_rad(i, j);
      if (!std::isfinite(v))
        throw_invalid("samples: expected finite values, got NaN or inf at row " +
                      std::to_string(i) + ", column " + std::to_string(j));
      data[size_t(i) * size_t(d) + size_t(j)] = v;
    }
  }
  auto impl = std::make_shared<Impl>(std::move(data), n, d, params);
  impl->index->buildIndex();
  impl->build_principal();
  impl_ = std::move(impl);
}

int FeasibleSpace::dim() const { return impl_->dim; }
std::ptrdiff_t FeasibleSpace::size() const { return impl_->size; }
const FeasibleIndexParams& FeasibleSpace::params() const { return impl_->params; }

const double* FeasibleSpace::sample(std::ptrdiff_t i) const {
  if (i < 0 || i >= impl_->size)
    throw std::out_of_range("sample: expected an index in [0, " + std::to_string(impl_->size) +
                            "), got " + std::to_string(i));
  return impl_->data.data() + size_t(i) * size_t(impl_->dim);
}

Eigen::Map<const RowMatrixXd> FeasibleSpace::samples() const {
  return {impl_->data.data(), impl_->size, impl_->dim};
}

std::ptrdiff_t FeasibleSpace::nearest(const double* theta, double* dist2) const {
  std::ptrdiff_t i = 0;
  double d2 = 0.0;
  knn(theta, 1, &i, &d2);
  if (dist2) *dist2 = d2;
  return i;
}

void FeasibleSpace::knn(const double* theta, int k, std::ptrdiff_t* indices, double* dist2) const {
  require(k >= 1 && k <= impl_->size, "k", "1 <= k <= " + std::to_string(impl_->size),
          std::to_string(k));
  require_finite_row(theta, impl_->dim, "theta");
  if (k == 1 && impl_->has_principal()) {
    const std::ptrdiff_t i = impl_->unique_nearest(theta);
    if (i >= 0) {
      indices[0] = i;
      // The main tree's distance to the same sample, bit for bit: FLANN's
      // functor on the same values (its reordered copy holds these).
      if (dist2)
        *dist2 = Distance()(theta, impl_->data.data() + size_t(i) * size_t(impl_->dim),
                            size_t(impl_->dim));
      return;
    }
  }
  // Small k (the NM inner loop asks k = 1) stays off the heap.
  constexpr int kStack = 32;
  size_t idx_stack[kStack];
  double d_stack[kStack];
  std::vector<size_t> idx_heap;
  std::vector<double> d_heap;
  size_t* idx = idx_stack;
  double* d = d_stack;
  if (k > kStack) {
    idx_heap.resize(size_t(k));
    d_heap.resize(size_t(k));
    idx = idx_heap.data();
    d = d_heap.data();
  }
  flann::KNNSimpleResultSet<double> result(static_cast<size_t>(k));
  impl_->index->findNeighbors(result, theta, impl_->search);
  // The forest with few checks can reach fewer than k samples, and copy() then
  // fills only those: the rest would be whatever the buffers held.
  if (result.size() < size_t(k))
    throw std::runtime_error("FeasibleSpace: the index found " + std::to_string(result.size()) +
                             " of the k = " + std::to_string(k) +
                             " nearest samples (an approximate index with too few checks?)");
  result.copy(idx, d, size_t(k), /*sorted=*/true);
  for (int j = 0; j < k; ++j) {
    indices[j] = std::ptrdiff_t(idx[j]);
    if (dist2) dist2[j] = d[j];
  }
}

void FeasibleSpace::knn_batch(const ConstRowMatrixRef& queries, int k,
                              Eigen::Ref<RowMatrixXi> indices, Eigen::Ref<RowMatrixXd> dist2,
                              int num_threads) const {
  check_batch(queries, k, indices, impl_->dim, impl_->size);
  require(dist2.rows() == queries.rows() && dist2.cols() == k, "dist2", "(M, k) matching queries",
          "a different shape");
  const std::ptrdiff_t m = queries.rows();
  // Row i starts at queries.data() + i * outerStride() (inner stride is 1).
  const auto row = [&](std::ptrdiff_t i) { return queries.data() + i * queries.outerStride(); };
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
  FirstError error;  // knn throws where the forest reaches fewer than k samples
#pragma omp parallel num_threads(threads)
  {
    std::vector<std::ptrdiff_t> idx(static_cast<size_t>(k));
    std::vector<double> d(static_cast<size_t>(k));
#pragma omp for schedule(static)
    for (std::ptrdiff_t i = 0; i < m; ++i) {
      if (!error.run([&] { knn(row(i), k, idx.data(), d.data()); })) continue;
      for (int j = 0; j < k; ++j) {
        indices(i, j) = int(idx[size_t(j)]);
        dist2(i, j) = d[size_t(j)];
      }
    }
  }
  error.rethrow();
}

void FeasibleSpace::nearest_set_batch(const ConstRowMatrixRef& queries, int k,
                                      Eigen::Ref<RowMatrixXi> indices, int num_threads) const {
  check_batch(queries, k, indices, impl_->dim, impl_->size);
  const std::ptrdiff_t m = queries.rows(), n = impl_->size;
  const int dim = impl_->dim;
  const auto row = [&](std::ptrdiff_t i) { return queries.data() + i * queries.outerStride(); };
  // Beyond this a float32 sum of dim squared differences could overflow (and
  // inf - inf would give NaN, which nth_element cannot order).
  const double limit = 1e18 / std::sqrt(double(dim));
  double max_abs = 0;
  for (std::ptrdiff_t i = 0; i < m; ++i)
    for (int j = 0; j < dim; ++j) max_abs = std::max(max_abs, std::abs(row(i)[j]));
  if (impl_->max_abs > limit || max_abs > limit) {
    char msg[160];
    std::snprintf(msg, sizeof msg,
                  "nearest_set: expected samples and queries within +-%.3g (float32 distances), "
                  "got %.3g",
                  limit, std::max(impl_->max_abs, max_abs));
    throw_invalid(msg);
  }
  const float* columns = impl_->columns.data();
  // Queries in groups, samples in blocks: a block of a column is read from
  // memory once per group, and the group's distances for it stay in L1.
  constexpr int kGroup = 4;
  constexpr std::ptrdiff_t kBlock = 256;
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads) if (m > 1)
  {
    std::vector<float> d(size_t(kGroup) * size_t(n));
    std::vector<int> picked(static_cast<size_t>(k));
    SmallestK smallest;
#pragma omp for schedule(dynamic, 1)
    for (std::ptrdiff_t g = 0; g < m; g += kGroup) {
      const int group = int(std::min<std::ptrdiff_t>(kGroup, m - g));
      // Sum_j (s_j - theta_j)^2 added in the order j = 0..dim-1 for every
      // sample: the compiler vectorises across samples, so the rounding is the
      // same on every x86-64 CPU (no kernel chosen at run time).
      for (std::ptrdiff_t i0 = 0; i0 < n; i0 += kBlock) {
        const std::ptrdiff_t i1 = std::min(n, i0 + kBlock);
        for (int r = 0; r < group; ++r) {
          float* dr = d.data() + size_t(r) * size_t(n);
          const double* theta = row(g + r);
          std::fill(dr + i0, dr + i1, 0.0f);
          // Four columns per pass (fewer loads and stores of dr), still added
          // one after the other.
          int j = 0;
          for (; j + 4 <= dim; j += 4) {
            const float* c0 = columns + size_t(j) * size_t(n);
            const float *c1 = c0 + n, *c2 = c1 + n, *c3 = c2 + n;
            const float t0 = float(theta[j]), t1 = float(theta[j + 1]), t2 = float(theta[j + 2]),
                        t3 = float(theta[j + 3]);
            for (std::ptrdiff_t i = i0; i < i1; ++i) {
              float v = dr[i];
              v += (c0[i] - t0) * (c0[i] - t0);
              v += (c1[i] - t1) * (c1[i] - t1);
              v += (c2[i] - t2) * (c2[i] - t2);
              v += (c3[i] - t3) * (c3[i] - t3);
              dr[i] = v;
            }
          }
          for (; j < dim; ++j) {
            const float* c = columns + size_t(j) * size_t(n);
            const float t = float(theta[j]);
            for (std::ptrdiff_t i = i0; i < i1; ++i) dr[i] += (c[i] - t) * (c[i] - t);
          }
        }
      }
      for (int r = 0; r < group; ++r) {
        smallest(d.data() + size_t(r) * size_t(n), n, k, picked.data());
        for (int j = 0; j < k; ++j) indices(g + r, j) = picked[size_t(j)];
      }
    }
  }
}

namespace {
struct FileCloser {
  void operator()(FILE* f) const {
    if (f) std::fclose(f);
  }
};
using File = std::unique_ptr<FILE, FileCloser>;

template <typename T>
void write_pod(FILE* f, const T& v, const std::string& path) {
  if (std::fwrite(&v, sizeof(T), 1, f) != 1) throw std::runtime_error("save: cannot write " + path);
}
template <typename T>
T read_pod(FILE* f, const std::string& path) {
  T v{};
  if (std::fread(&v, sizeof(T), 1, f) != 1)
    throw std::invalid_argument("load: " + path + " is truncated or not a FeasibleSpace file");
  return v;
}
}  // namespace

void FeasibleSpace::save(const std::string& path) const {
  File f(std::fopen(path.c_str(), "wb"));
  if (!f) throw std::runtime_error("save: cannot open " + path + " for writing");
  const Impl& m = *impl_;
  if (std::fwrite(kMagic, 1, sizeof(kMagic), f.get()) != sizeof(kMagic))
    throw std::runtime_error("save: cannot write " + path);
  write_pod(f.get(), std::int64_t(m.size), path);
  write_pod(f.get(), std::int32_t(m.dim), path);
  write_pod(f.get(), std::int32_t(m.params.type), path);
  write_pod(f.get(), std::int32_t(m.params.trees), path);
  write_pod(f.get(), std::int32_t(m.params.checks), path);
  write_pod(f.get(), std::int32_t(m.params.leaf_max_size), path);
  if (std::fwrite(m.data.data(), sizeof(double), m.data.size(), f.get()) != m.data.size())
    throw std::runtime_error("save: cannot write " + path);
  // FLANN's serialisation of the trees (the dataset itself is not repeated).
  m.index->saveIndex(f.get());
  // Trailer: read the body back and hash it.
  if (std::fflush(f.get()) != 0) throw std::runtime_error("save: cannot write " + path);
  File r(std::fopen(path.c_str(), "rb"));
  if (!r || std::fseek(r.get(), 0, SEEK_END) != 0)
    throw std::runtime_error("save: cannot read back " + path);
  const long end = std::ftell(r.get());
  if (end < long(sizeof(kMagic)) || std::fseek(r.get(), long(sizeof(kMagic)), SEEK_SET) != 0)
    throw std::runtime_error("save: cannot read back " + path);
  std::vector<unsigned char> body(size_t(end) - sizeof(kMagic));
  if (std::fread(body.data(), 1, body.size(), r.get()) != body.size())
    throw std::runtime_error("save: cannot read back " + path);
  write_pod(f.get(), std::uint64_t(body.size()), path);
  write_pod(f.get(), fnv1a(body.data(), body.size()), path);
  if (std::fflush(f.get()) != 0) throw std::runtime_error("save: cannot write " + path);
}

FeasibleSpace FeasibleSpace::load(const std::string& path) {
  File f(std::fopen(path.c_str(), "rb"));
  if (!f) throw std::invalid_argument("load: cannot open " + path);
  char magic[sizeof(kMagic)];
  if (std::fread(magic, 1, sizeof(magic), f.get()) != sizeof(magic) ||
      std::memcmp(magic, kMagic, sizeof(kMagic)) != 0)
    throw std::invalid_argument("load: " + path +
                                " is not a FeasibleSpace file (bad signature or an older version)");
  // Check the trailer before parsing anything else.
  constexpr long kTrailer = 2 * sizeof(std::uint64_t);
  if (std::fseek(f.get(), 0, SEEK_END) != 0)
    throw std::invalid_argument("load: cannot read " + path);
  const long end = std::ftell(f.get());
  if (end < long(sizeof(kMagic)) + kTrailer)
    throw std::invalid_argument("load: " + path + " is truncated");
  const size_t body_size = size_t(end - kTrailer) - sizeof(kMagic);
  {
    std::vector<unsigned char> body(body_size);
    if (std::fseek(f.get(), long(sizeof(kMagic)), SEEK_SET) != 0 ||
        std::fread(body.data(), 1, body.size(), f.get()) != body.size())
      throw std::invalid_argument("load: cannot read " + path);
    const auto stored_size = read_pod<std::uint64_t>(f.get(), path);
    const auto stored_hash = read_pod<std::uint64_t>(f.get(), path);
    if (stored_size != body_size || stored_hash != fnv1a(body.data(), body.size()))
      throw std::invalid_argument("load: " + path + " is truncated or corrupt (checksum mismatch)");
    if (std::fseek(f.get(), long(sizeof(kMagic)), SEEK_SET) != 0)
      throw std::invalid_argument("load: cannot read " + path);
  }
  const auto n = read_pod<std::int64_t>(f.get(), path);
  const auto d = read_pod<std::int32_t>(f.get(), path);
  FeasibleIndexParams p;
  const auto type = read_pod<std::int32_t>(f.get(), path);
  p.trees = read_pod<std::int32_t>(f.get(), path);
  p.checks = read_pod<std::int32_t>(f.get(), path);
  p.leaf_max_size = read_pod<std::int32_t>(f.get(), path);
  if (n < 1 || d < 1 || (type != 0 && type != 1) ||
      std::uint64_t(n) * std::uint64_t(d) > body_size / sizeof(double))
    throw std::invalid_argument("load: " + path + " has a corrupt header");
  p.type = FeasibleIndexParams::Type(type);
  check_params(p);
  std::vector<double> data(size_t(n) * size_t(d));
  if (std::fread(data.data(), sizeof(double), data.size(), f.get()) != data.size())
    throw std::invalid_argument("load: " + path + " is truncated");
  auto impl = std::make_shared<Impl>(std::move(data), std::ptrdiff_t(n), int(d), p);
  try {
    impl->index->loadIndex(f.get());
  } catch (const std::exception& e) {
    throw std::invalid_argument("load: " + path + ": corrupt index (" + e.what() + ")");
  }
  impl->build_principal();
  return FeasibleSpace(std::shared_ptr<const Impl>(std::move(impl)));
}

}  // namespace handtrack
