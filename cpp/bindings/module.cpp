// handtrack._core: the compiled core. Each area binds itself in its own file;
// this one only assembles the module and translates exceptions.
#include <stdexcept>

#include "common.hpp"

namespace py = pybind11;
using namespace handtrack::bindings;

PYBIND11_MODULE(_core, m) {
  m.doc() =
      "handtrack compiled core (C++17): kinematics, projection, likelihood, "
      "feasible space, Nelder-Mead";
  // std::invalid_argument -> ValueError is pybind11's default; out_of_range ->
  // IndexError; anything else derived from std::exception -> RuntimeError.
  bind_hand_model(m);
  bind_projection(m);
  bind_image_cues(m);
  bind_likelihood(m);
  bind_feasible_space(m);
  bind_nelder_mead(m);
  bind_tracker(m);
}
