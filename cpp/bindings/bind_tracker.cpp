// Bindings: HandEvaluator (the whole-state likelihood) and the batched
// tracker stage. Type conversion, GIL release and argument checks only.
#include <omp.h>

#include <cmath>

#include "common.hpp"
#include "handtrack/tracker.hpp"

namespace handtrack::bindings {

namespace {

NelderMeadOptions stage_options(double eps, int max_iter, bool adaptive, int n,
                                const FeasibleSpace* feasible, bool stop_at_shrink) {
  if (!(eps > 0) || max_iter < 1)
    throw py::value_error("eps/max_iter: expected eps > 0 and max_iter >= 1");
  NelderMeadOptions o;
  o.coefficients =
      adaptive ? NelderMeadCoefficients::adaptive(n) : NelderMeadCoefficients::standard();
  o.stop_at_shrink = stop_at_shrink;
  o.eps = eps;
  o.max_iter = max_iter;
  o.feasible = feasible;
  o.finger_offset = 0;
  return o;
}

ScoreOptions score_options(const std::string& hidden, double hidden_sample_log, double hidden_blend,
                           const py::object& prior_sigma) {
  if (!std::isfinite(hidden_sample_log))
    throw py::value_error("hidden_sample_log: expected a finite number");
  if (!(hidden_blend >= 0 && hidden_blend <= 1))
    throw py::value_error("hidden_blend: expected a number in [0, 1]");
  ScoreOptions s;
  if (hidden == "drop")
    s.hidden = ScoreOptions::Hidden::kDrop;
  else if (hidden == "constant")
    s.hidden = ScoreOptions::Hidden::kConstant;
  else if (hidden == "mean")
    s.hidden = ScoreOptions::Hidden::kMean;
  else if (hidden == "blend")
    s.hidden = ScoreOptions::Hidden::kBlend;
  else
    throw py::value_error("hidden: expected 'drop', 'constant', 'mean' or 'blend', got '" + hidden +
                          "'");
  s.hidden_sample_log = hidden_sample_log;
  s.hidden_blend = hidden_blend;
  if (!prior_sigma.is_none()) {
    auto a = as_rows(prior_sigma, kStateDim, "prior_sigma");
    if (a.shape(0) != 1) throw py::value_error("prior_sigma: expected shape (26,)");
    s.prior_sigma = Eigen::Map<const Eigen::VectorXd>(a.data(), kStateDim);
  }
  return s;
}

}  // namespace

void bind_tracker(py::module_& m) {
  py::class_<HandEvaluator>(m, "HandEvaluator",
                            "log p(z | x) of whole states: projection + Sec. 5 likelihood.")
      .def(py::init<const Projector&, const LikelihoodConfig&>(), py::arg("projector"),
           py::arg("config") = LikelihoodConfig())
      .def_property_readonly("projector", &HandEvaluator::projector)
      .def(
          "log_likelihood",
          [](const HandEvaluator& e, const Observation& obs, const py::object& states,
             int num_threads) {
            auto arr = as_rows(states, kStateDim, "states");
            Eigen::VectorXd out;
            {
              py::gil_scoped_release release;
              out = e.log_likelihood(obs, rows_view(arr), num_threads);
            }
            return out;
          },
          py::arg("observation"), py::arg("states"), py::arg("num_threads") = 0,
          "states (N, 26) -> log p(z | x) (N,), on all cores by default")
      .def(
          "parts",
          [](const HandEvaluator& e, const Observation& obs, const py::object& state) {
            auto arr = as_rows(state, kStateDim, "state");
            if (arr.shape(0) != 1)
              throw py::value_error("state: expected one state of shape (26,)");
            HandModel::check_state(arr.data(), "state");
            if (obs.width != e.projector().camera().width ||
                obs.height != e.projector().camera().height)
              throw py::value_error("observation: expected the camera's image size");
            ProjectedHand ws;
            return e.evaluate(obs, arr.data(), ws);
          },
          py::arg("observation"), py::arg("state"), "The likelihood's terms for one state")
      .def(
          "objective",
          [](const HandEvaluator& e, const Observation& obs, const py::object& states) {
            auto arr = as_rows(states, kStateDim, "states");
            require_finite(arr, "states");
            if (obs.width != e.projector().camera().width ||
                obs.height != e.projector().camera().height)
              throw py::value_error("observation: expected the camera's image size");
            Eigen::VectorXd out(arr.shape(0));
            {
              py::gil_scoped_release release;
              ProjectedHand ws;
              for (py::ssize_t i = 0; i < arr.shape(0); ++i)
                out[i] = e.objective(obs, arr.data() + i * kStateDim, ws);
            }
            return out;
          },
          py::arg("observation"), py::arg("states"),
          "f(x) = -log p(z | x) plus the joint-limit penalty (what NM minimises)");

  m.def(
      "clutter_edge_log",
      [](const HandEvaluator& e, const Observation& obs, int count, unsigned seed) {
        py::gil_scoped_release release;
        return clutter_edge_log(obs, e.likelihood(), count, seed);
      },
      py::arg("evaluator"), py::arg("observation"), py::arg("count") = 4096, py::arg("seed") = 0,
      "Mean Sec. 5 log p_k of random samples over the image (what clutter alone scores)");
  m.def(
      "tracking_log_likelihood",
      [](const HandEvaluator& e, const Observation& obs, const py::object& states,
         const std::string& hidden, double hidden_sample_log, int num_threads,
         double hidden_blend) {
        auto arr = as_rows(states, kStateDim, "states");
        require_finite(arr, "states");
        if (obs.width != e.projector().camera().width ||
            obs.height != e.projector().camera().height)
          throw py::value_error("observation: expected the camera's image size");
        for (py::ssize_t i = 0; i < arr.shape(0); ++i)
          HandModel::check_state(arr.data() + i * kStateDim, "states");
        const ScoreOptions score =
            score_options(hidden, hidden_sample_log, hidden_blend, py::none());
        Eigen::VectorXd out(arr.shape(0));
        const double* x = arr.data();
        const py::ssize_t n = arr.shape(0);
        {
          py::gil_scoped_release release;
          const int threads = num_threads > 0 ? num_threads : omp_get_max_threads();
#pragma omp parallel num_threads(threads) if (n > 8)
          {
            ProjectedHand ws;
#pragma omp for schedule(dynamic, 16)
            for (py::ssize_t i = 0; i < n; ++i)
              out[i] = tracking_log_likelihood(e, obs, x + i * kStateDim, score, ws);
          }
        }
        return out;
      },
      py::arg("evaluator"), py::arg("observation"), py::arg("states"), py::arg("hidden") = "mean",
      py::arg("hidden_sample_log") = 0.0, py::arg("num_threads") = 0, py::arg("hidden_blend") = 0.5,
      "states (N, 26) -> log p(z | x), hidden samples credited as run_stage's `hidden` says");
  m.def(
      "run_stage",
      [](const HandEvaluator& e, const Observation& obs, const py::object& fixed_states,
         const py::object& simplices, std::vector<int> free, bool two_stage,
         const FeasibleSpace* feasible, double eps_discrete, double eps_continuous,
         int max_iter_discrete, int max_iter_continuous, bool adaptive, int num_threads,
         const std::string& hidden, double hidden_sample_log, const py::object& prior_sigma,
         bool stop_at_shrink, double hidden_blend) {
        auto fixed = as_rows(fixed_states, kStateDim, "fixed_states");
        require_finite(fixed, "fixed_states");
        auto s = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(simplices);
        const py::ssize_t n = py::ssize_t(free.size());
        if (!s || s.ndim() != 3 || s.shape(0) != fixed.shape(0) || s.shape(1) != n + 1 ||
            s.shape(2) != n)
          throw py::value_error("simplices: expected shape (" + std::to_string(fixed.shape(0)) +
                                ", " + std::to_string(n + 1) + ", " + std::to_string(n) +
                                "), got " + (s ? shape_str(s) : std::string("a non-array")));
        require_finite(s, "simplices");
        if (two_stage && feasible == nullptr)
          throw py::value_error("feasible: two_stage needs a FeasibleSpace");
        if (two_stage && feasible->dim() != n)
          throw py::value_error("feasible: expected dimension " + std::to_string(n) + ", got " +
                                std::to_string(feasible->dim()));
        std::vector<RowMatrixXd> simp(size_t(s.shape(0)));
        for (py::ssize_t i = 0; i < s.shape(0); ++i)
          simp[size_t(i)] = Eigen::Map<const RowMatrixXd>(s.data() + i * (n + 1) * n, n + 1, n);
        StageOptions o;
        o.free = std::move(free);
        o.two_stage = two_stage;
        o.discrete = stage_options(eps_discrete, max_iter_discrete, adaptive, int(n), feasible,
                                   stop_at_shrink);
        o.continuous = stage_options(eps_continuous, max_iter_continuous, adaptive, int(n), nullptr,
                                     stop_at_shrink);
        o.score = score_options(hidden, hidden_sample_log, hidden_blend, prior_sigma);
        std::vector<StageResult> r;
        {
          py::gil_scoped_release release;
          r = run_stage(e, obs, rows_view(fixed), simp, o, num_threads);
        }
        const py::ssize_t mm = py::ssize_t(r.size());
        RowMatrixXd state(mm, kStateDim), best(mm, kStateDim);
        Eigen::VectorXd ll(mm), bf(mm);
        py::array_t<bool> conv(mm);
        py::array_t<int64_t> nit(mm), nfev(mm), shrinks_d(mm), shrinks_c(mm);
        for (py::ssize_t i = 0; i < mm; ++i) {
          state.row(i) = r[size_t(i)].state.transpose();
          best.row(i) = r[size_t(i)].best_state.transpose();
          ll[i] = r[size_t(i)].log_likelihood;
          bf[i] = r[size_t(i)].best_objective;
          conv.mutable_at(i) = r[size_t(i)].converged;
          nit.mutable_at(i) = r[size_t(i)].nit;
          nfev.mutable_at(i) = r[size_t(i)].nfev;
          shrinks_d.mutable_at(i) = r[size_t(i)].shrinks_discrete;
          shrinks_c.mutable_at(i) = r[size_t(i)].shrinks_continuous;
        }
        py::dict d;
        d["state"] = state;
        d["best_state"] = best;
        d["log_likelihood"] = ll;
        d["best_objective"] = bf;
        d["converged"] = conv;
        d["nit"] = nit;
        d["nfev"] = nfev;
        d["shrinks_discrete"] = shrinks_d;
        d["shrinks_continuous"] = shrinks_c;
        return d;
      },
      py::arg("evaluator"), py::arg("observation"), py::arg("fixed_states"), py::arg("simplices"),
      py::arg("free"), py::arg("two_stage") = false, py::arg("feasible") = nullptr,
      py::arg("eps_discrete") = 1e-2, py::arg("eps_continuous") = 1e-4,
      py::arg("max_iter_discrete") = 100, py::arg("max_iter_continuous") = 200,
      py::arg("adaptive") = true, py::arg("num_threads") = 0, py::arg("hidden") = "mean",
      py::arg("hidden_sample_log") = 0.0, py::arg("prior_sigma") = py::none(),
      py::arg("stop_at_shrink") = false, py::arg("hidden_blend") = 0.5,
      R"doc(One tracker stage: M Nelder-Mead searches on all cores (GIL released).

fixed_states (M, 26): each search's start; entries outside `free` stay fixed.
simplices (M, n+1, n): initial simplices over the `free` entries.
two_stage: NM^d (vertices snapped to `feasible`) then NM^c (Eq. 2); else NM^c only.
hidden: how hidden edge samples score ('drop' as the paper, 'constant' = hidden_sample_log
each, 'mean' = the mean of the visible ones, 'blend' = hidden_blend x that mean +
(1 - hidden_blend) x hidden_sample_log; see tracker.hpp);
prior_sigma: None or (26,) temporal prior std around each start (<= 0: none).
stop_at_shrink: end each search where it would shrink (NelderMeadOptions).
Returns a dict: state (M, 26) Eq. 4 centroids, best_state, log_likelihood (M,)
at the centroid, best_objective, converged (Eq. 3), nit, nfev, shrinks_discrete (NM^d),
shrinks_continuous (NM^c).)doc");
}

}  // namespace handtrack::bindings
