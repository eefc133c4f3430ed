#include "common.hpp"

namespace handtrack::bindings {

void bind_image_cues(py::module_& m) { (void)m; }

}  // namespace handtrack::bindings
