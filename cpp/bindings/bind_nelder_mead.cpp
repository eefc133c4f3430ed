#include "common.hpp"

namespace handtrack::bindings {

void bind_nelder_mead(py::module_& m) { (void)m; }

}  // namespace handtrack::bindings
