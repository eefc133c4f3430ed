// Argument checks that throw std::invalid_argument with "expected ..., got ...".
// The bindings translate std::invalid_argument to ValueError. And FirstError, which
// carries an exception out of an OpenMP loop.
#pragma once

#include <exception>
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

// An exception must not leave an OpenMP region (the process would terminate), so each
// iteration runs under `run` and the first exception any thread caught is rethrown
// after the region by `rethrow`.
class FirstError {
 public:
  // Runs f(); true if it returned, false if it threw (the exception is kept if first).
  template <class F>
  bool run(F&& f) noexcept {
    try {
      f();
      return true;
    } catch (...) {
#pragma omp critical(handtrack_first_error)
      if (!error_) error_ = std::current_exception();
      return false;
    }
  }
  void rethrow() const {
    if (error_) std::rethrow_exception(error_);
  }

 private:
  std::exception_ptr error_;
};

}  // namespace handtrack
