#include "handtrack/feasible_space.hpp"

#include <omp.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <flann/flann.hpp>
#include <limits>
#include <stdexcept>
#include <tuple>
#include <utility>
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
// Version 3 adds the principal-axis frame after the samples; version 2 files
// (no frame) still load.
constexpr char kMagic[8] = {'H', 'T', 'F', 'S', 'P', 'C', '0', '3'};
constexpr char kMagicV2[8] = {'H', 'T', 'F', 'S', 'P', 'C', '0', '2'};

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
  }
}

void require_finite_row(const double* x, int n, const char* name) {
  for (int j = 0; j < n; ++j)
    if (!std::isfinite(x[j]))
      throw_invalid(std::string(name) + ": expected finite values, got NaN or inf at entry " +
                    std::to_string(j));
}

// FLANN's KNN result sets keep the first of equally distant samples they meet,
// so which one wins a tie depends on the tree. Glove angles are quantised and
// ties are common. This set keeps every candidate within a hair of the k-th
// best (the tree's frame may round distances differently from the samples'
// own), then ranks them by (distance in the samples' frame, index): the answer
// is the same for any tree and any frame.
class TieExactResultSet : public flann::ResultSet<double> {
 public:
  explicit TieExactResultSet(size_t k) : k_(k) { kept_.reserve(k + 8); }

  bool full() const override { return kept_.size() >= k_; }
  double worstDist() const override { return worst_; }
  void addPoint(double dist, size_t index) override {
    if (dist > worst_) return;
    kept_.insert(std::upper_bound(kept_.begin(), kept_.end(), std::make_pair(dist, index)),
                 {dist, index});
    if (kept_.size() < k_) return;
    const double kth = kept_[k_ - 1].first;
    worst_ = kth + kth * kRelSlack + kAbsSlack;
    while (kept_.size() > k_ && kept_.back().first > worst_) kept_.pop_back();
  }

  // The k nearest by (squared distance in the samples' frame, index).
  template <typename Dist2>
  void ranked(const Dist2& dist2, std::ptrdiff_t* indices, double* d2) {
    for (auto& c : kept_) c.first = dist2(std::ptrdiff_t(c.second));
    std::sort(kept_.begin(), kept_.end());
    for (size_t j = 0; j < k_; ++j) {
      indices[j] = std::ptrdiff_t(kept_[j].second);
      d2[j] = kept_[j].first;
    }
  }

 private:
  // Far above the rounding of a rotated squared distance (~1e-15 relative),
  // far below any real gap; the absolute term covers distances near zero.
  static constexpr double kRelSlack = 1e-9, kAbsSlack = 1e-12;
  size_t k_;
  double worst_ = std::numeric_limits<double>::max();
  std::vector<std::pair<double, size_t>> kept_;
};

}  // namespace

struct FeasibleSpace::Impl {
  int dim = 0;
  std::ptrdiff_t size = 0;
  FeasibleIndexParams params;
  std::vector<double> data;  // (size, dim) row-major, the samples as given
  // The frame the trees live in: y = axes * (x - mean), axes (dim, dim)
  // row-major with orthonormal rows. Empty when params.principal_axes is off.
  std::vector<double> mean, axes;
  std::vector<double> tree_data;  // the samples in that frame; FLANN points into it
  std::unique_ptr<Index> index;
  flann::SearchParams search;

  Impl(std::vector<double> samples, std::ptrdiff_t n, int d, const FeasibleIndexParams& p,
       std::vector<double> frame_mean = {}, std::vector<double> frame_axes = {})
      : dim(d),
        size(n),
        params(p),
        data(std::move(samples)),
        mean(std::move(frame_mean)),
        axes(std::move(frame_axes)) {
    double* points = data.data();
    if (params.principal_axes) {
      if (axes.empty()) principal_frame();
      tree_data.resize(data.size());
      for (std::ptrdiff_t i = 0; i < size; ++i)
        to_frame(data.data() + i * dim, tree_data.data() + i * dim);
      points = tree_data.data();
    }
    flann::Matrix<double> m(points, size_t(size), size_t(dim));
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

  // Mean and eigenvectors of the samples' covariance, largest eigenvalue first.
  void principal_frame() {
    const Eigen::Map<const RowMatrixXd> x(data.data(), size, dim);
    const Eigen::RowVectorXd mu = x.colwise().mean();
    const RowMatrixXd centred = x.rowwise() - mu;
    const Eigen::MatrixXd cov = centred.transpose() * centred;
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
    mean.assign(mu.data(), mu.data() + dim);
    axes.resize(size_t(dim) * size_t(dim));
    // Eigen sorts eigenvalues ascending; the trees want the widest axis first.
    const Eigen::MatrixXd& v = eig.eigenvectors();
    for (int r = 0; r < dim; ++r)
      for (int c = 0; c < dim; ++c) axes[size_t(r) * size_t(dim) + size_t(c)] = v(c, dim - 1 - r);
  }

  void to_frame(const double* x, double* y) const {
    for (int r = 0; r < dim; ++r) {
      const double* a = axes.data() + size_t(r) * size_t(dim);
      double s = 0.0;
      for (int c = 0; c < dim; ++c) s += a[c] * (x[c] - mean[size_t(c)]);
      y[r] = s;
    }
  }

  // FLANN's own squared distance, so that the values equal those of a tree in
  // the samples' frame bit for bit.
  double dist2_to(const double* theta, std::ptrdiff_t i) const {
    return Distance()(theta, data.data() + i * dim, size_t(dim));
  }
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
  const Impl& m = *impl_;
  TieExactResultSet result(static_cast<size_t>(k));
  if (m.params.principal_axes) {
    constexpr int kStackDim = 64;
    double y_stack[kStackDim];
    std::vector<double> y_heap;
    double* y = y_stack;
    if (m.dim > kStackDim) {
      y_heap.resize(size_t(m.dim));
      y = y_heap.data();
    }
    m.to_frame(theta, y);
    m.index->findNeighbors(result, y, m.search);
  } else {
    m.index->findNeighbors(result, theta, m.search);
  }
  double d_stack[32];
  std::vector<double> d_heap;
  double* d = dist2;
  if (!d) {
    if (k > 32) d_heap.resize(size_t(k));
    d = k > 32 ? d_heap.data() : d_stack;
  }
  result.ranked([&](std::ptrdiff_t i) { return m.dist2_to(theta, i); }, indices, d);
}

void FeasibleSpace::knn_batch(const ConstRowMatrixRef& queries, int k,
                              Eigen::Ref<RowMatrixXi> indices, Eigen::Ref<RowMatrixXd> dist2,
                              int num_threads) const {
  require(queries.cols() == impl_->dim, "queries", "(M, " + std::to_string(impl_->dim) + ")",
          "(" + std::to_string(queries.rows()) + ", " + std::to_string(queries.cols()) + ")");
  require(k >= 1 && k <= impl_->size, "k", "1 <= k <= " + std::to_string(impl_->size),
          std::to_string(k));
  require(indices.rows() == queries.rows() && indices.cols() == k, "indices",
          "(M, k) matching queries", "a different shape");
  require(dist2.rows() == queries.rows() && dist2.cols() == k, "dist2", "(M, k) matching queries",
          "a different shape");
  const std::ptrdiff_t m = queries.rows();
  // Row i starts at queries.data() + i * outerStride() (inner stride is 1).
  const auto row = [&](std::ptrdiff_t i) { return queries.data() + i * queries.outerStride(); };
  for (std::ptrdiff_t i = 0; i < m; ++i) require_finite_row(row(i), impl_->dim, "queries");
  const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads)
  {
    std::vector<std::ptrdiff_t> idx(static_cast<size_t>(k));
    std::vector<double> d(static_cast<size_t>(k));
#pragma omp for schedule(static)
    for (std::ptrdiff_t i = 0; i < m; ++i) {
      knn(row(i), k, idx.data(), d.data());
      for (int j = 0; j < k; ++j) {
        indices(i, j) = int(idx[size_t(j)]);
        dist2(i, j) = d[size_t(j)];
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
  write_pod(f.get(), std::int32_t(m.params.principal_axes), path);
  const auto write_doubles = [&](const std::vector<double>& v) {
    if (std::fwrite(v.data(), sizeof(double), v.size(), f.get()) != v.size())
      throw std::runtime_error("save: cannot write " + path);
  };
  write_doubles(m.data);
  // The frame itself, not recomputed on load: the trees must see the very
  // points they were built from.
  if (m.params.principal_axes) {
    write_doubles(m.mean);
    write_doubles(m.axes);
  }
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
      (std::memcmp(magic, kMagic, sizeof(kMagic)) != 0 &&
       std::memcmp(magic, kMagicV2, sizeof(kMagicV2)) != 0))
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
  const bool v2 = std::memcmp(magic, kMagicV2, sizeof(kMagicV2)) == 0;
  const auto principal = v2 ? 0 : read_pod<std::int32_t>(f.get(), path);
  const std::uint64_t frame = principal ? std::uint64_t(d) * (std::uint64_t(d) + 1) : 0;
  if (n < 1 || d < 1 || d > 4096 || (type != 0 && type != 1) ||
      (principal != 0 && principal != 1) ||
      std::uint64_t(n) * std::uint64_t(d) + frame > body_size / sizeof(double))
    throw std::invalid_argument("load: " + path + " has a corrupt header");
  p.type = FeasibleIndexParams::Type(type);
  p.principal_axes = principal == 1;
  check_params(p);
  const auto read_doubles = [&](size_t count) {
    std::vector<double> v(count);
    if (std::fread(v.data(), sizeof(double), v.size(), f.get()) != v.size())
      throw std::invalid_argument("load: " + path + " is truncated");
    return v;
  };
  std::vector<double> data = read_doubles(size_t(n) * size_t(d));
  std::vector<double> mean, axes;
  if (p.principal_axes) {
    mean = read_doubles(size_t(d));
    axes = read_doubles(size_t(d) * size_t(d));
  }
  auto impl = std::make_shared<Impl>(std::move(data), std::ptrdiff_t(n), int(d), p, std::move(mean),
                                     std::move(axes));
  try {
    impl->index->loadIndex(f.get());
  } catch (const std::exception& e) {
    throw std::invalid_argument("load: " + path + ": corrupt index (" + e.what() + ")");
  }
  return FeasibleSpace(std::shared_ptr<const Impl>(std::move(impl)));
}

}  // namespace handtrack
