// Argument checks that throw std::invalid_argument with "expected ..., got ...".
// The bindings translate std::invalid_argument to ValueError.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace handtrack {

[[noreturn]] inline void throw_invalid(const std::string& what) {
  throw std::invalid_argument(what);
}

// Throws unless `condition`; the message names the argument.
inline void require(bool condition, const std::string& argument, const std::string& expected,
                    const std::string& got) {
  if (!condition) throw_invalid(argument + ": expected " + expected + ", got " + got);
}

}  // namespace handtrack
