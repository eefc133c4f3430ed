// Python view of the Nelder-Mead engine: options from keyword arguments, a
// Python-callable objective adaptor, results as read-only objects. The batched
// calls run C++ objectives only and release the GIL.
#include <cmath>

#include "common.hpp"
#include "handtrack/nelder_mead.hpp"

namespace handtrack::bindings {

namespace {

// f(x) for a Python callable: x is passed as a fresh (n,) float64 array (the
// callable may keep or modify it), the return value must convert to float.
// Holds the GIL; used by single searches only.
class PyObjective : public Objective {
 public:
  PyObjective(py::function fn, int n) : fn_(std::move(fn)), n_(n) {}
  int dim() const override { return n_; }
  double evaluate(const double* x) override {
    py::array_t<double> a(n_);
    std::copy(x, x + n_, a.mutable_data());
    py::object y = fn_(a);
    py::array ya = py::array::ensure(y);
    if (!ya || ya.size() != 1)
      throw py::value_error("fun: expected a scalar return value, got " +
                            std::string(py::str(py::type::of(y))) +
                            (ya ? " of shape " + shape_str(ya) : std::string()));
    return py::float_(ya.attr("item")()).cast<double>();
  }

 private:
  py::function fn_;
  int n_;
};

NelderMeadOptions make_options(const py::object& feasible, int finger_offset, double eps,
                               int max_iter, double rho, double chi, double psi, double sigma,
                               bool reseed_degenerate, bool memoize_samples = true,
                               bool stop_at_shrink = false) {
  NelderMeadOptions o;
  o.coefficients = {rho, chi, psi, sigma};
  o.eps = eps;
  o.max_iter = max_iter;
  o.feasible = feasible.is_none() ? nullptr : feasible.cast<const FeasibleSpace*>();
  o.finger_offset = finger_offset;
  o.reseed_degenerate = reseed_degenerate;
  o.memoize_samples = memoize_samples;
  o.stop_at_shrink = stop_at_shrink;
  return o;
}

// With a feasible space the vertices are snapped to their nearest sample:
// keep squared distances finite (see bind_feasible_space.cpp).
constexpr double kMaxFeasibleCoordinate = 1e100;

std::vector<RowMatrixXd> simplices_from(const py::handle& obj, const py::object& feasible) {
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (!a || a.ndim() != 3 || a.shape(0) < 1 || a.shape(2) < 1 || a.shape(1) != a.shape(2) + 1)
    throw py::value_error("initial_simplices: expected shape (M, n+1, n) with M, n >= 1, got " +
                          (a ? shape_str(a) : std::string("a non-array")));
  require_finite(a, "initial_simplices");
  if (!feasible.is_none()) require_bounded(a, "initial_simplices", kMaxFeasibleCoordinate);
  const py::ssize_t m = a.shape(0), rows = a.shape(1), n = a.shape(2);
  std::vector<RowMatrixXd> out(static_cast<size_t>(m));
  for (py::ssize_t i = 0; i < m; ++i)
    out[size_t(i)] = Eigen::Map<const RowMatrixXd>(a.data() + i * rows * n, rows, n);
  return out;
}

ObjectiveFactory test_factory(const std::string& name, int n) {
  make_test_objective(name, n);  // validate now, with the GIL held
  return [name, n] { return make_test_objective(name, n); };
}

}  // namespace

void bind_nelder_mead(py::module_& m) {
  py::class_<NelderMeadResult>(m, "NelderMeadResult",
                               "Result of one Nelder-Mead search (see handtrack.nelder_mead).")
      .def_readonly("x", &NelderMeadResult::x, "(n,) best vertex")
      .def_readonly("fun", &NelderMeadResult::fun, "f(x)")
      .def_readonly("nit", &NelderMeadResult::nit, "iterations done")
      .def_readonly("nfev", &NelderMeadResult::nfev, "objective evaluations")
      .def_readonly("simplex", &NelderMeadResult::simplex, "(n+1, n) final simplex, best first")
      .def_readonly("fvals", &NelderMeadResult::fvals, "(n+1,) f at the simplex rows")
      .def_readonly("centroid", &NelderMeadResult::centroid, "(n,) Eq. 4 centroid")
      .def_readonly("converged", &NelderMeadResult::converged, "Eq. 3 met before max_iter")
      .def_readonly("reseeds", &NelderMeadResult::reseeds,
                    "NM^d: degenerate (coinciding) vertices re-seeded")
      .def_readonly("shrinks", &NelderMeadResult::shrinks,
                    "shrink steps (each evaluates n vertices, less NM^d's cached ones)")
      .def_readonly("cached", &NelderMeadResult::cached,
                    "NM^d over Psi alone: vertices whose f was known from an earlier visit "
                    "to the same sample (not counted in nfev)")
      .def("__repr__", [](const NelderMeadResult& r) {
        return "NelderMeadResult(fun=" + std::to_string(r.fun) + ", nit=" + std::to_string(r.nit) +
               ", nfev=" + std::to_string(r.nfev) +
               ", converged=" + (r.converged ? "True" : "False") + ")";
      });

  py::class_<TwoStageResult>(m, "TwoStageResult", "NM^d then NM^c (Eq. 2).")
      .def_readonly("discrete", &TwoStageResult::discrete)
      .def_readonly("continuous", &TwoStageResult::continuous)
      .def_property_readonly("nit", &TwoStageResult::nit)
      .def_property_readonly("nfev", &TwoStageResult::nfev);

  m.def(
      "_nelder_mead",
      [](const py::function& fun, const py::handle& initial_simplex, const py::object& feasible,
         int finger_offset, double eps, int max_iter, double rho, double chi, double psi,
         double sigma, bool reseed_degenerate, bool memoize_samples, bool stop_at_shrink) {
        py::array raw = py::array::ensure(initial_simplex);
        if (!raw || raw.ndim() != 2 || raw.shape(1) < 1)
          throw py::value_error("initial_simplex: expected shape (n+1, n), got " +
                                (raw ? shape_str(raw) : std::string("a non-array")));
        auto s = as_rows(raw, raw.shape(1), "initial_simplex");
        require_finite(s, "initial_simplex");
        if (!feasible.is_none()) require_bounded(s, "initial_simplex", kMaxFeasibleCoordinate);
        PyObjective f(fun, int(s.shape(1)));
        const auto o = make_options(feasible, finger_offset, eps, max_iter, rho, chi, psi, sigma,
                                    reseed_degenerate, memoize_samples, stop_at_shrink);
        return nelder_mead(f, rows_view(s), o);
      },
      py::arg("fun"), py::arg("initial_simplex"), py::arg("feasible"), py::arg("finger_offset"),
      py::arg("eps"), py::arg("max_iter"), py::arg("rho"), py::arg("chi"), py::arg("psi"),
      py::arg("sigma"), py::arg("reseed_degenerate"), py::arg("memoize_samples"),
      py::arg("stop_at_shrink") = false);

  m.def(
      "_nelder_mead_batch",
      [](const std::string& objective, const py::handle& initial_simplices,
         const py::object& feasible, int finger_offset, double eps, int max_iter, double rho,
         double chi, double psi, double sigma, bool reseed_degenerate, int num_threads) {
        const auto s = simplices_from(initial_simplices, feasible);
        const auto factory = test_factory(objective, int(s[0].cols()));
        const auto o = make_options(feasible, finger_offset, eps, max_iter, rho, chi, psi, sigma,
                                    reseed_degenerate);
        py::gil_scoped_release release;
        return nelder_mead_batch(factory, s, o, num_threads);
      },
      py::arg("objective"), py::arg("initial_simplices"), py::arg("feasible"),
      py::arg("finger_offset"), py::arg("eps"), py::arg("max_iter"), py::arg("rho"), py::arg("chi"),
      py::arg("psi"), py::arg("sigma"), py::arg("reseed_degenerate"), py::arg("num_threads"));

  m.def(
      "_two_stage_nelder_mead_batch",
      [](const std::string& objective, const py::handle& initial_simplices,
         const py::object& feasible, int finger_offset, double eps_discrete, double eps_continuous,
         int max_iter_discrete, int max_iter_continuous, double rho, double chi, double psi,
         double sigma, bool reseed_degenerate, int num_threads) {
        if (feasible.is_none())
          throw py::value_error(
              "feasible: expected a FeasibleSpace for the discrete stage, got None");
        const auto s = simplices_from(initial_simplices, feasible);
        const auto factory = test_factory(objective, int(s[0].cols()));
        const auto d = make_options(feasible, finger_offset, eps_discrete, max_iter_discrete, rho,
                                    chi, psi, sigma, reseed_degenerate);
        const auto c = make_options(py::none(), 0, eps_continuous, max_iter_continuous, rho, chi,
                                    psi, sigma, reseed_degenerate);
        py::gil_scoped_release release;
        return two_stage_nelder_mead_batch(factory, s, d, c, num_threads);
      },
      py::arg("objective"), py::arg("initial_simplices"), py::arg("feasible"),
      py::arg("finger_offset"), py::arg("eps_discrete"), py::arg("eps_continuous"),
      py::arg("max_iter_discrete"), py::arg("max_iter_continuous"), py::arg("rho"), py::arg("chi"),
      py::arg("psi"), py::arg("sigma"), py::arg("reseed_degenerate"), py::arg("num_threads"));

  m.def(
      "make_initial_simplex",
      [](const Eigen::VectorXd& x0, const Eigen::VectorXd& steps) {
        for (Eigen::Index i = 0; i < x0.size(); ++i)
          if (!std::isfinite(x0[i])) throw py::value_error("x0: expected finite values");
        return make_initial_simplex(x0, steps);
      },
      py::arg("x0"), py::arg("steps"),
      "(n+1, n) simplex: x0 and x0 + steps[i] * e_i (absolute steps).");

  m.def(
      "test_objective",
      [](const std::string& name, const py::handle& x) {
        py::array raw = py::array::ensure(x);
        if (!raw || raw.ndim() != 1)
          throw py::value_error("x: expected a 1-D array, got " +
                                (raw ? shape_str(raw) : std::string("a non-array")));
        auto a = as_rows(raw, raw.shape(0), "x");
        auto f = make_test_objective(name, int(a.shape(1)));
        return f->evaluate(a.data());
      },
      py::arg("name"), py::arg("x"),
      "Value of a built-in C++ test objective (sphere, quadratic, rosenbrock, griewank, "
      "shekel, six_hump_camel) at x.");
}

}  // namespace handtrack::bindings
