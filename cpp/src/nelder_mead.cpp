#include "handtrack/nelder_mead.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <unordered_map>
#include <utility>

#include "handtrack/error.hpp"
#include "handtrack/state.hpp"

namespace handtrack {

NelderMeadCoefficients NelderMeadCoefficients::adaptive(int n) {
  require(n >= 1, "n", "a dimension >= 1", std::to_string(n));
  const double d = double(n);
  return {1.0, 1.0 + 2.0 / d, 0.75 - 1.0 / (2.0 * d), 1.0 - 1.0 / d};
}

RowMatrixXd make_initial_simplex(const ConstVectorRef& x0, const ConstVectorRef& steps) {
  const Eigen::Index n = x0.size();
  require(n >= 1, "x0", "at least one entry", "an empty vector");
  require(steps.size() == n, "steps", std::to_string(n) + " entries (one per parameter)",
          std::to_string(steps.size()));
  RowMatrixXd s(n + 1, n);
  s.rowwise() = x0.transpose();
  for (Eigen::Index i = 0; i < n; ++i) {
    require(steps[i] != 0.0 && std::isfinite(steps[i]), "steps",
            "finite non-zero steps (a zero step makes the simplex degenerate)",
            "steps[" + std::to_string(i) + "] = " + std::to_string(steps[i]));
    s(i + 1, i) += steps[i];
  }
  return s;
}

namespace {

void check_options(const NelderMeadOptions& o, int n) {
  const auto& c = o.coefficients;
  require(c.rho > 0.0, "coefficients.rho", "> 0", std::to_string(c.rho));
  require(c.chi > 1.0, "coefficients.chi", "> 1", std::to_string(c.chi));
  require(c.psi > 0.0 && c.psi < 1.0, "coefficients.psi", "in (0, 1)", std::to_string(c.psi));
  require(c.sigma >= 0.0 && c.sigma < 1.0, "coefficients.sigma", "in [0, 1)",
          std::to_string(c.sigma));
  require(o.eps >= 0.0 && std::isfinite(o.eps), "eps", "a finite value >= 0",
          std::to_string(o.eps));
  require(o.max_iter >= 0, "max_iter", ">= 0", std::to_string(o.max_iter));
  if (o.feasible) {
    require(o.finger_offset >= 0 && o.finger_offset + o.feasible->dim() <= n, "finger_offset",
            "0 <= finger_offset and finger_offset + feasible.dim (" +
                std::to_string(o.feasible->dim()) + ") <= n (" + std::to_string(n) + ")",
            std::to_string(o.finger_offset));
  }
}

void check_simplex(const ConstRowMatrixRef& s, int n) {
  require(n >= 1, "objective", "dim() >= 1", std::to_string(n));
  require(s.rows() == n + 1 && s.cols() == n, "initial_simplex",
          "shape (n+1, n) = (" + std::to_string(n + 1) + ", " + std::to_string(n) + ")",
          "(" + std::to_string(s.rows()) + ", " + std::to_string(s.cols()) + ")");
  for (Eigen::Index i = 0; i < s.rows(); ++i)
    for (Eigen::Index j = 0; j < s.cols(); ++j)
      if (!std::isfinite(s(i, j)))
        throw_invalid("initial_simplex: expected finite values, got NaN or inf at vertex " +
                      std::to_string(i) + ", entry " + std::to_string(j));
}

// One Nelder-Mead run. Vertices live in fixed slots; `ord_` lists the slots by
// ascending f (scipy's sorted `sim`), so sorting moves n+1 ints, not rows.
class Engine {
 public:
  Engine(Objective& f, const NelderMeadOptions& o)
      : f_(f),
        o_(o),
        n_(f.dim()),
        m_(size_t(n_) + 1),
        sim_(m_ * size_t(n_)),
        fsim_(m_),
        ord_(m_),
        xbar_(size_t(n_)),
        xr_(size_t(n_)),
        xe_(size_t(n_)),
        xc_(size_t(n_)),
        old_(size_t(n_)) {
    if (o_.feasible) {
      const size_t k = size_t(std::min<std::ptrdiff_t>(o_.feasible->size(), n_ + 2));
      nn_idx_.resize(k);
      nn_d2_.resize(k);
      memo_ = o_.memoize_samples && o_.finger_offset == 0 && o_.feasible->dim() == n_;
    }
  }

  NelderMeadResult run(const ConstRowMatrixRef& s0, const Eigen::VectorXd* f0) {
    for (size_t j = 0; j < m_; ++j) {
      for (int i = 0; i < n_; ++i) v(j)[i] = s0(Eigen::Index(j), i);
      ord_[j] = int(j);
    }
    bool moved_initial = false;
    std::vector<std::ptrdiff_t> initial_sample(m_, -1);  // NM^d: the Ψ sample at each vertex
    if (o_.feasible) {
      // NM^d starts on Ψ: project the initial vertices too.
      for (size_t j = 0; j < m_; ++j) {
        std::copy(v(j), v(j) + n_, old_.begin());
        initial_sample[j] = project(v(j), int(j));
        moved_initial = moved_initial || !std::equal(old_.begin(), old_.end(), v(j));
      }
    }
    const bool reuse = f0 && !moved_initial;
    for (size_t j = 0; j < m_; ++j)
      fsim_[j] = reuse ? (*f0)[Eigen::Index(j)] : eval(v(j), initial_sample[j]);
    sort();

    const auto& c = o_.coefficients;
    const double n = double(n_);
    int nit = 0;
    bool converged = false;
    while (nit < o_.max_iter) {
      const int best = ord_[0];
      const int worst = ord_[m_ - 1];
      const double f_best = fsim_[size_t(best)];
      const double f_second = fsim_[size_t(ord_[m_ - 2])];
      const double f_worst = fsim_[size_t(worst)];
      const double* xw = v(size_t(worst));

      // Centroid of all vertices but the worst, summed in rank order as numpy's
      // np.add.reduce(sim[:-1], 0) / N does.
      std::copy(v(size_t(ord_[0])), v(size_t(ord_[0])) + n_, xbar_.begin());
      for (size_t r = 1; r + 1 < m_; ++r) {
        const double* x = v(size_t(ord_[r]));
        for (int i = 0; i < n_; ++i) xbar_[size_t(i)] += x[i];
      }
      for (int i = 0; i < n_; ++i) xbar_[size_t(i)] /= n;

      // Reflection.
      for (int i = 0; i < n_; ++i)
        xr_[size_t(i)] = (1.0 + c.rho) * xbar_[size_t(i)] - c.rho * xw[i];
      const double fxr = trial(xr_.data(), worst);

      const double* accept = nullptr;
      double f_accept = 0.0;
      bool shrink = false;
      if (fxr < f_best) {
        // Expansion.
        const double rc = c.rho * c.chi;
        for (int i = 0; i < n_; ++i)
          xe_[size_t(i)] = (1.0 + c.rho * c.chi) * xbar_[size_t(i)] - rc * xw[i];
        const double fxe = trial(xe_.data(), worst);
        if (fxe < fxr) {
          accept = xe_.data();
          f_accept = fxe;
        } else {
          accept = xr_.data();
          f_accept = fxr;
        }
      } else if (fxr < f_second) {
        accept = xr_.data();
        f_accept = fxr;
      } else if (fxr < f_worst) {
        // Outside contraction.
        const double pr = c.psi * c.rho;
        for (int i = 0; i < n_; ++i)
          xc_[size_t(i)] = (1.0 + c.psi * c.rho) * xbar_[size_t(i)] - pr * xw[i];
        const double fxc = trial(xc_.data(), worst);
        if (fxc <= fxr) {
          accept = xc_.data();
          f_accept = fxc;
        } else {
          shrink = true;
        }
      } else {
        // Inside contraction.
        for (int i = 0; i < n_; ++i)
          xc_[size_t(i)] = (1.0 - c.psi) * xbar_[size_t(i)] + c.psi * xw[i];
        const double fxcc = trial(xc_.data(), worst);
        if (fxcc < f_worst) {
          accept = xc_.data();
          f_accept = fxcc;
        } else {
          shrink = true;
        }
      }

      if (shrink && o_.stop_at_shrink) break;  // this iteration is not done

      // Eq. 3: Σ_j ‖x_j^k − x_j^{k+1}‖², vertices followed by identity.
      double moved = 0.0;
      if (!shrink) {
        double* w = v(size_t(worst));
        for (int i = 0; i < n_; ++i) {
          const double d = accept[i] - w[i];
          moved += d * d;
          w[i] = accept[i];
        }
        fsim_[size_t(worst)] = f_accept;
      } else {
        const double* x0 = v(size_t(best));
        for (size_t r = 1; r < m_; ++r) {
          const int slot = ord_[r];
          double* x = v(size_t(slot));
          std::copy(x, x + n_, old_.begin());
          for (int i = 0; i < n_; ++i) x[i] = x0[i] + c.sigma * (x[i] - x0[i]);
          const std::ptrdiff_t sample = o_.feasible ? project(x, slot) : -1;
          fsim_[size_t(slot)] = eval(x, sample);
          for (int i = 0; i < n_; ++i) {
            const double d = x[i] - old_[size_t(i)];
            moved += d * d;
          }
        }
        ++shrinks_;
      }
      ++nit;
      sort();
      if (moved < o_.eps) {
        converged = true;
        break;
      }
    }
    return result(nit, converged);
  }

 private:
  double* v(size_t slot) { return sim_.data() + slot * size_t(n_); }

  // f(x). `sample` >= 0: x is that sample of Ψ (NM^d). When the whole vector
  // is a sample (memo_), f is a function of the index, and a discrete search
  // revisits samples often (shrinks and contractions snap back onto them),
  // so each sample is evaluated once per search: same result, fewer calls.
  double eval(const double* x, std::ptrdiff_t sample = -1) {
    if (memo_ && sample >= 0) {
      const auto hit = memo_f_.find(sample);
      if (hit != memo_f_.end()) {
        ++cached_;
        return hit->second;
      }
    }
    ++nfev_;
    double y = f_.evaluate(x);
    if (std::isnan(y)) y = std::numeric_limits<double>::infinity();
    if (memo_ && sample >= 0) memo_f_.emplace(sample, y);
    return y;
  }

  // A candidate vertex that would replace `slot`: on Ψ for NM^d, then f.
  double trial(double* x, int slot) {
    const std::ptrdiff_t sample = o_.feasible ? project(x, slot) : -1;
    return eval(x, sample);
  }

  bool coincides(const double* x, int slot) const {
    for (size_t j = 0; j < m_; ++j) {
      if (int(j) == slot) continue;
      const double* y = sim_.data() + j * size_t(n_);
      if (std::equal(x, x + n_, y)) return true;
    }
    return false;
  }

  // [θ]⁺ (Sec. 3.2) on the finger sub-vector of x, which will occupy `slot`.
  // Returns the index of the sample now in x.
  std::ptrdiff_t project(double* x, int slot) {
    const FeasibleSpace& fs = *o_.feasible;
    double* theta = x + o_.finger_offset;
    const int d = fs.dim();
    const auto put = [&](std::ptrdiff_t i) {
      const double* s = fs.sample(i);
      std::copy(s, s + d, theta);
      return i;
    };
    // The nearest sample alone first: in 20-D the exact kd-tree search for
    // one neighbour costs a fraction of one for n+2.
    const std::ptrdiff_t nearest = fs.nearest(theta);
    if (!o_.reseed_degenerate) return put(nearest);
    std::copy(theta, theta + d, query_.begin());
    put(nearest);
    if (!coincides(x, slot)) return nearest;
    // It coincides with another vertex. The n+2 nearest samples: at most n
    // other vertices can block them, so one is free whenever Ψ has that many.
    const int k = int(nn_idx_.size());
    fs.knn(query_.data(), k, nn_idx_.data(), nn_d2_.data());
    for (int r = 0; r < k; ++r) {
      put(nn_idx_[size_t(r)]);
      if (!coincides(x, slot)) {
        ++reseeds_;
        return nn_idx_[size_t(r)];
      }
    }
    // Ψ too small to avoid a coincidence: keep the nearest sample.
    return put(nearest);
  }

  // Stable insertion sort of the slots by f: ties keep their previous rank and
  // the new vertex (last rank) goes after the vertices it ties with.
  void sort() {
    for (size_t r = 1; r < m_; ++r) {
      const int slot = ord_[r];
      const double fv = fsim_[size_t(slot)];
      size_t q = r;
      while (q > 0 && fsim_[size_t(ord_[q - 1])] > fv) {
        ord_[q] = ord_[q - 1];
        --q;
      }
      ord_[q] = slot;
    }
  }

  NelderMeadResult result(int nit, bool converged) const {
    NelderMeadResult r;
    r.simplex.resize(Eigen::Index(m_), n_);
    r.fvals.resize(Eigen::Index(m_));
    for (size_t k = 0; k < m_; ++k) {
      const double* x = sim_.data() + size_t(ord_[k]) * size_t(n_);
      for (int i = 0; i < n_; ++i) r.simplex(Eigen::Index(k), i) = x[i];
      r.fvals[Eigen::Index(k)] = fsim_[size_t(ord_[k])];
    }
    r.centroid = r.simplex.colwise().mean().transpose();  // Eq. 4
    r.x = r.simplex.row(0).transpose();
    r.fun = r.fvals[0];
    r.converged = converged;
    r.nit = nit;
    r.nfev = nfev_;
    r.reseeds = reseeds_;
    r.shrinks = shrinks_;
    r.cached = cached_;
    return r;
  }

  Objective& f_;
  const NelderMeadOptions& o_;
  const int n_;
  const size_t m_;  // n + 1 vertices
  std::vector<double> sim_;
  std::vector<double> fsim_;
  std::vector<int> ord_;
  std::vector<double> xbar_, xr_, xe_, xc_, old_;
  std::vector<std::ptrdiff_t> nn_idx_;
  std::vector<double> nn_d2_;
  std::vector<double> query_ = std::vector<double>(size_t(o_.feasible ? o_.feasible->dim() : 0));
  bool memo_ = false;
  std::unordered_map<std::ptrdiff_t, double> memo_f_;  // NM^d: f per sample index
  int shrinks_ = 0;
  std::int64_t nfev_ = 0;
  std::int64_t cached_ = 0;
  int reseeds_ = 0;
};

void check_two_stage(const NelderMeadOptions& discrete, const NelderMeadOptions& continuous) {
  require(discrete.feasible != nullptr, "discrete.feasible", "a FeasibleSpace (NM^d)", "none");
  require(continuous.feasible == nullptr, "continuous.feasible", "none (NM^c is continuous)",
          "a FeasibleSpace");
}

// Runs body(i, objective) for i in [0, m) on up to num_threads threads, each
// with its own objective; rethrows the first exception after the loop.
template <typename Body>
void parallel_over(const ObjectiveFactory& make_objective, std::ptrdiff_t m, int num_threads,
                   int n_expected, Body body) {
  require(bool(make_objective), "make_objective", "a callable factory", "an empty function");
  if (m == 0) return;
  int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
  threads = int(std::min<std::ptrdiff_t>(threads, m));
  std::vector<std::unique_ptr<Objective>> objectives;
  for (int t = 0; t < threads; ++t) {
    objectives.push_back(make_objective());
    require(objectives.back() != nullptr, "make_objective", "a non-null objective", "nullptr");
    require(objectives.back()->dim() == n_expected, "make_objective",
            "objectives of dim " + std::to_string(n_expected),
            std::to_string(objectives.back()->dim()));
  }
  FirstError error;
#pragma omp parallel for num_threads(threads) schedule(dynamic, 1)
  for (std::ptrdiff_t i = 0; i < m; ++i)
    error.run([&] { body(i, *objectives[size_t(omp_get_thread_num())]); });
  error.rethrow();
}

}  // namespace

NelderMeadResult nelder_mead(Objective& f, const ConstRowMatrixRef& initial_simplex,
                             const NelderMeadOptions& options,
                             const Eigen::VectorXd* initial_fvals) {
  const int n = f.dim();
  check_simplex(initial_simplex, n);
  check_options(options, n);
  if (initial_fvals)
    require(initial_fvals->size() == n + 1, "initial_fvals", std::to_string(n + 1) + " values",
            std::to_string(initial_fvals->size()));
  Engine engine(f, options);
  return engine.run(initial_simplex, initial_fvals);
}

TwoStageResult two_stage_nelder_mead(Objective& f, const ConstRowMatrixRef& initial_simplex,
                                     const NelderMeadOptions& discrete,
                                     const NelderMeadOptions& continuous) {
  check_two_stage(discrete, continuous);
  TwoStageResult r;
  r.discrete = nelder_mead(f, initial_simplex, discrete);  // S*' = NM^d(S0), Eq. 2
  r.continuous =
      nelder_mead(f, r.discrete.simplex, continuous, &r.discrete.fvals);  // S* = NM^c(S*')
  return r;
}

std::vector<NelderMeadResult> nelder_mead_batch(const ObjectiveFactory& make_objective,
                                                const std::vector<RowMatrixXd>& initial_simplices,
                                                const NelderMeadOptions& options, int num_threads) {
  const std::ptrdiff_t m = std::ptrdiff_t(initial_simplices.size());
  std::vector<NelderMeadResult> out(static_cast<size_t>(m));
  if (m == 0) return out;
  const int n = int(initial_simplices[0].cols());
  for (const auto& s : initial_simplices) check_simplex(s, n);
  check_options(options, n);
  parallel_over(make_objective, m, num_threads, n, [&](std::ptrdiff_t i, Objective& f) {
    out[size_t(i)] = nelder_mead(f, initial_simplices[size_t(i)], options);
  });
  return out;
}

std::vector<TwoStageResult> two_stage_nelder_mead_batch(
    const ObjectiveFactory& make_objective, const std::vector<RowMatrixXd>& initial_simplices,
    const NelderMeadOptions& discrete, const NelderMeadOptions& continuous, int num_threads) {
  check_two_stage(discrete, continuous);
  const std::ptrdiff_t m = std::ptrdiff_t(initial_simplices.size());
  std::vector<TwoStageResult> out(static_cast<size_t>(m));
  if (m == 0) return out;
  const int n = int(initial_simplices[0].cols());
  for (const auto& s : initial_simplices) check_simplex(s, n);
  check_options(discrete, n);
  check_options(continuous, n);
  parallel_over(make_objective, m, num_threads, n, [&](std::ptrdiff_t i, Objective& f) {
    out[size_t(i)] = two_stage_nelder_mead(f, initial_simplices[size_t(i)], discrete, continuous);
  });
  return out;
}

// ---- SubspaceObjective ----

SubspaceObjective::SubspaceObjective(std::unique_ptr<Objective> full,
                                     const ConstVectorRef& fixed_point,
                                     std::vector<int> free_indices)
    : full_(std::move(full)), point_(fixed_point), free_(std::move(free_indices)) {
  require(full_ != nullptr, "full", "an objective", "nullptr");
  require(point_.size() == full_->dim(), "fixed_point",
          std::to_string(full_->dim()) + " entries (full objective dim)",
          std::to_string(point_.size()));
  require(!free_.empty(), "free_indices", "at least one index", "none");
  for (int i : free_)
    require(i >= 0 && i < full_->dim(), "free_indices",
            "indices in [0, " + std::to_string(full_->dim()) + ")", std::to_string(i));
}

std::unique_ptr<SubspaceObjective> SubspaceObjective::fingers(std::unique_ptr<Objective> full,
                                                              const ConstVectorRef& state) {
  std::vector<int> idx(kNumFingerDofs);
  for (int i = 0; i < kNumFingerDofs; ++i) idx[size_t(i)] = kFingerOffset + i;
  return std::make_unique<SubspaceObjective>(std::move(full), state, std::move(idx));
}

std::unique_ptr<SubspaceObjective> SubspaceObjective::global(std::unique_ptr<Objective> full,
                                                             const ConstVectorRef& state) {
  std::vector<int> idx(kNumGlobalDofs);
  for (int i = 0; i < kNumGlobalDofs; ++i) idx[size_t(i)] = i;
  return std::make_unique<SubspaceObjective>(std::move(full), state, std::move(idx));
}

double SubspaceObjective::evaluate(const double* x) {
  for (size_t i = 0; i < free_.size(); ++i) point_[free_[i]] = x[i];
  return full_->evaluate(point_.data());
}

Eigen::VectorXd SubspaceObjective::expand(const ConstVectorRef& x) const {
  require(x.size() == dim(), "x", std::to_string(dim()) + " entries", std::to_string(x.size()));
  Eigen::VectorXd p = point_;
  for (size_t i = 0; i < free_.size(); ++i) p[free_[i]] = x[Eigen::Index(i)];
  return p;
}

// ---- Classic test objectives ----

namespace {

class FunctionObjective : public Objective {
 public:
  using Fn = double (*)(const double*, int);
  FunctionObjective(Fn fn, int n) : fn_(fn), n_(n) {}
  int dim() const override { return n_; }
  double evaluate(const double* x) override { return fn_(x, n_); }

 private:
  Fn fn_;
  int n_;
};

double sphere(const double* x, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += x[i] * x[i];
  return s;
}

double quadratic(const double* x, int n) {
  double s = 0.0;
  for (int i = 0; i < n; ++i) s += double(i + 1) * (x[i] - 1.0) * (x[i] - 1.0);
  return s;
}

// Same expression as scipy.optimize.rosen.
double rosenbrock(const double* x, int n) {
  double s = 0.0;
  for (int i = 0; i + 1 < n; ++i) {
    const double a = x[i + 1] - x[i] * x[i];
    const double b = 1.0 - x[i];
    s += 100.0 * a * a + b * b;
  }
  return s;
}

double griewank(const double* x, int n) {
  double s = 0.0;
  double p = 1.0;
  for (int i = 0; i < n; ++i) {
    s += x[i] * x[i] / 4000.0;
    p *= std::cos(x[i] / std::sqrt(double(i + 1)));
  }
  return 1.0 + s - p;
}

double shekel(const double* x, int /*n = 4*/) {
  static const double beta[10] = {1, 2, 2, 4, 4, 6, 3, 7, 5, 5};
  static const double c[4][10] = {{4, 1, 8, 6, 3, 2, 5, 8, 6, 7},
                                  {4, 1, 8, 6, 7, 9, 3, 1, 2, 3.6},
                                  {4, 1, 8, 6, 3, 2, 5, 8, 6, 7},
                                  {4, 1, 8, 6, 7, 9, 3, 1, 2, 3.6}};
  double s = 0.0;
  for (int i = 0; i < 10; ++i) {
    double d = 0.1 * beta[i];
    for (int j = 0; j < 4; ++j) d += (x[j] - c[j][i]) * (x[j] - c[j][i]);
    s -= 1.0 / d;
  }
  return s;
}

double six_hump_camel(const double* x, int /*n = 2*/) {
  const double a = x[0];
  const double b = x[1];
  return (4.0 - 2.1 * a * a + a * a * a * a / 3.0) * a * a + a * b + (-4.0 + 4.0 * b * b) * b * b;
}

}  // namespace

std::unique_ptr<Objective> make_test_objective(const std::string& name, int n) {
  require(n >= 1, "n", "a dimension >= 1", std::to_string(n));
  FunctionObjective::Fn fn = nullptr;
  if (name == "sphere") {
    fn = sphere;
  } else if (name == "quadratic") {
    fn = quadratic;
  } else if (name == "rosenbrock") {
    require(n >= 2, "n", "n >= 2 for rosenbrock", std::to_string(n));
    fn = rosenbrock;
  } else if (name == "griewank") {
    fn = griewank;
  } else if (name == "shekel") {
    require(n == 4, "n", "4 for shekel", std::to_string(n));
    fn = shekel;
  } else if (name == "six_hump_camel") {
    require(n == 2, "n", "2 for six_hump_camel", std::to_string(n));
    fn = six_hump_camel;
  } else {
    throw_invalid(
        "name: expected one of sphere, quadratic, rosenbrock, griewank, shekel, "
        "six_hump_camel, got '" +
        name + "'");
  }
  return std::make_unique<FunctionObjective>(fn, n);
}

}  // namespace handtrack
