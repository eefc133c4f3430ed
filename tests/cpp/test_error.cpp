// FirstError: an exception thrown inside an OpenMP loop comes out after it.
#include <gtest/gtest.h>
#include <omp.h>

#include <atomic>
#include <stdexcept>
#include <string>

#include "handtrack/error.hpp"

namespace handtrack {
namespace {

TEST(FirstError, CarriesOneOfTheThrownExceptionsOutOfAParallelLoop) {
  FirstError error;
  std::atomic<int> completed{0}, failed{0};
#pragma omp parallel for num_threads(2) schedule(dynamic, 1)
  for (int i = 0; i < 100; ++i) {
    const bool ok = error.run([&] {
      if (i == 17 || i == 60) throw std::runtime_error("iteration " + std::to_string(i));
      ++completed;
    });
    if (!ok) ++failed;
  }
  // Every other iteration ran to its end; the two that threw said so.
  EXPECT_EQ(completed.load(), 98);
  EXPECT_EQ(failed.load(), 2);
  try {
    error.rethrow();
    FAIL() << "rethrow did not throw";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_TRUE(what == "iteration 17" || what == "iteration 60") << what;
  }
}

TEST(FirstError, RethrowsNothingWhereNothingThrew) {
  FirstError error;
  EXPECT_TRUE(error.run([] {}));
  EXPECT_NO_THROW(error.rethrow());
}

}  // namespace
}  // namespace handtrack
