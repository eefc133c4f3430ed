#include "common.hpp"

namespace handtrack::bindings {

void bind_likelihood(py::module_& m) { (void)m; }

}  // namespace handtrack::bindings
