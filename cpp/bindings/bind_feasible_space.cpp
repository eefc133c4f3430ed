#include "common.hpp"

namespace handtrack::bindings {

void bind_feasible_space(py::module_& m) { (void)m; }

}  // namespace handtrack::bindings
