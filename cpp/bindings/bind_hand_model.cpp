#include "common.hpp"

namespace handtrack::bindings {

void bind_hand_model(py::module_& m) { (void)m; }

}  // namespace handtrack::bindings
